"""Scratch probe (session 29): where a datagen pool's fixed cost goes, worker by worker.

Runs ``run_tasks`` on datagen's own setup and task, wrapped to stamp wall-clock times: the
worker's first import (this module, unpickled before datagen's), its setup's start and end,
and each scene's start and end. Prints one JSON line per pool with the per-worker medians.
Usage: python3 pool_timeline.py KIND OBJECTS WORKERS SCENES_A_WORKER
"""
import json
import os
import sys
import time

T_IMPORT = time.time()  # this module is the first thing a spawned worker unpickles


def _old_warm_up(modules=("tsdf",), device="cpu"):
    """The warm-up before session 29: Warp's start inside the build lock."""
    import fcntl, importlib, tempfile
    from pathlib import Path
    import warp as wp
    with open(Path(tempfile.gettempdir()) / "nbv_mj-warp.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for name in modules:
            wp.load_module(importlib.import_module(f"nbv_mj.kernels.{name}"), device=device)


def setup(context, config, models):
    from nbv_mj.training.datagen import start_datagen_worker
    if os.environ.get("NBV_PROBE_WARM") == "old":
        import nbv_mj.kernels.warm
        nbv_mj.kernels.warm.warm_up = _old_warm_up
    t0 = time.time()
    state = start_datagen_worker(context, config, models)
    return {"state": state, "import": T_IMPORT, "setup0": t0, "setup1": time.time(), "first": None}


def task(worker, scene_id):
    from nbv_mj.training.datagen import datagen_scene
    t0 = time.time()
    r = datagen_scene(worker["state"], scene_id)
    first = worker["first"] is None
    worker["first"] = False
    stamps = {k: worker[k] for k in ("import", "setup0", "setup1")} if first else {}
    return {"pid": os.getpid(), "t0": t0, "t1": time.time(), "cpu": r.timing, "first": first, **stamps}


def main():
    kind, objects, workers, per = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import numpy as np
    from pool_timeline import setup as s, task as t  # by module name, so the workers import it
    from nbv_mj.executor import Job, run_tasks
    from nbv_mj.sim.object_sets import load_object_set
    from nbv_mj.training.datagen import DatagenConfig
    t_start = time.time()
    models = load_object_set(objects)
    t_loaded = time.time()
    config = DatagenConfig(scene=kind, objects=objects, progress=False)
    rows = list(run_tasks(Job(s, (config, models), t), range(workers * per), workers))
    t_end = time.time()
    first = [r for r in rows if r["first"]]
    rel = lambda key: float(np.median([r[key] - t_loaded for r in first]))
    dur = np.array([r["t1"] - r["t0"] for r in rows])
    fdur = np.array([r["t1"] - r["t0"] for r in first])
    print(json.dumps({
        "kind": kind, "workers": workers, "scenes": len(rows), "load_set_s": t_loaded - t_start,
        "worker_import_median_s": rel("import"), "worker_import_max_s": max(r["import"] - t_loaded for r in first),
        "setup_start_median_s": rel("setup0"), "setup_end_median_s": rel("setup1"),
        "setup_end_max_s": max(r["setup1"] - t_loaded for r in first),
        "warm": os.environ.get("NBV_PROBE_WARM", "new"),
        "setup_s_sorted": sorted(round(r["setup1"] - r["setup0"], 2) for r in first),
        "setup_end_s_sorted": sorted(round(r["setup1"] - t_loaded, 2) for r in first),
        "first_scene_start_median_s": rel("t0"), "first_scene_s_median": float(np.median(fdur)),
        "later_scene_s_median": float(np.median(dur[[not r["first"] for r in rows]])) if len(rows) > len(first) else None,
        "scene_s_mean": float(dur.mean()),
        "last_start_s": max(r["t0"] for r in rows) - t_loaded, "last_end_s": max(r["t1"] for r in rows) - t_loaded,
        "pool_wall_s": t_end - t_loaded,
        "idle_tail_s_mean": float(np.mean([t_end - max(r["t1"] for r in rows if r["pid"] == p)
                                           for p in {r["pid"] for r in rows}])),
        "first_scene_cpu": {k: float(np.median([r["cpu"][k] for r in first])) for k in first[0]["cpu"]},
        "later_scene_cpu": {k: float(np.median([r["cpu"][k] for r in rows if not r["first"]])) for k in first[0]["cpu"]}
        if len(rows) > len(first) else None,
    }))


if __name__ == "__main__":
    main()
