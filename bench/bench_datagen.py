"""Grasp-data generation benchmark: labelled grasps per second per core, positive rate, phases.

Usage: ``MUJOCO_GL=egl python bench/bench_datagen.py [--scenes N] [--kinds packed pile]
[--objects SET] [--pile-objects SET] [--vgn] [--single] [--workers W [W ...]]
[--pool-scenes N [N2]] [--tsdf warp|numpy] [--json]``.

With ``--vgn`` each kind also runs on VGN's meshes (``vgn:packed/train`` and
``vgn:pile/train``, rows named ``datagen_<kind>_vgn_...``) next to the baseline on
``--objects``, in the same run, with the ratio of their grasps per CPU second.

Each kind runs ``--scenes`` scenes of the default :class:`~nbv_mj.training.datagen.DatagenConfig`
in this process (one core) and reports, per kind:

- ``datagen_<kind>_grasps_per_cpu_s``: labelled grasps per CPU second of this process, i.e. per
  core (rendering threads included); ``..._per_wall_s``: the same per wall second. The default
  config labels robustly (a success is re-tried under perturbation), so these are robust
  labels; ``datagen_<kind>_trials_per_label`` counts the physics trials each label cost;
- with ``--single``: the same scenes labelled by one trial per candidate (rows
  ``datagen_<kind>_single_...``) and ``datagen_<kind>_robust_vs_single_grasps_per_cpu_s_ratio``,
  the cost of robust labels measured in the same run;
- ``datagen_<kind>_positive_rate`` and ``datagen_<kind>_positives_per_cpu_s``: after balancing,
  the positives are what a dataset keeps, so they are the throughput that counts;
- ``datagen_<kind>_<phase>_cpu_ms_per_scene``: scene generation, free-hand world build,
  rendering + TSDF fusion, and the trials;
- with ``--workers W``: ``datagen_<kind>_pool_grasps_per_s``, a real ``run_datagen`` with W
  worker processes (``--pool-scenes`` scenes per worker, default 4; wall clock, startup
  included) into a temporary directory. Several values (``--workers 2 14``) run one pool each,
  in the same call, and ``datagen_<kind>_pool_W_vs_<first>_ratio`` compares each with the
  first (a 16-core host against a 2-worker run).
- with two ``--pool-scenes`` lengths (``--pool-scenes 8 24``): each worker count runs a pool of
  each, and the difference of the two separates a pool's fixed cost (the workers' start, the
  last stragglers) from its rate once running, what a long data run gets:
  ``datagen_<kind>_pool_running_grasps_per_s`` (the extra labels over the extra wall time),
  ``datagen_<kind>_pool_fixed_s``, and ``datagen_<kind>_pool_running_W_vs_<first>_ratio``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import replace

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from _common import emit, machine, value  # noqa: E402

NOTES = ("scenes", "grasps", "objects", "workers", "tsdf")


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Point file descriptor 1 at stderr for the block: the pool's worker processes inherit it
    and print Warp's start-up banner there, which kept ``--json``'s stdout from being JSON lines."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def bench_kind(kind: str, objects: str, scenes: int, workers: list[int], tsdf: str,
               label: str | None = None, pool_scenes: tuple[int, ...] = (4,), robust: bool = True) -> list[dict]:
    from nbv_mj.training.datagen import DatagenConfig, generate_scene, run_datagen
    from nbv_mj.training.grasp_trial import Outcome
    from nbv_mj.sim.object_sets import load_object_set

    models = load_object_set(objects)
    config = DatagenConfig(scene=kind, objects=objects, progress=False, tsdf_backend=tsdf)
    if not robust:
        config = replace(config, robust=None)
    generate_scene(10_000, config, models)  # warm-up: kernel load, first GL context
    cpu, wall = time.process_time(), time.perf_counter()
    phases: Counter = Counter()
    outcomes = []
    trials = 0
    for i in range(scenes):
        result = generate_scene(i, config, models)
        phases.update(result.timing)
        outcomes.append(result.outcomes)
        trials += result.trials
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    o = np.concatenate(outcomes)
    kind_name = label or kind
    ctx = {"scenes": scenes, "grasps": len(o), "objects": objects, "tsdf": tsdf}
    pos = int((o == Outcome.SUCCESS).sum())
    results = [
        value(f"datagen_{kind_name}_grasps_per_cpu_s", len(o) / cpu, "1/s", **ctx),
        value(f"datagen_{kind_name}_grasps_per_wall_s", len(o) / wall, "1/s", **ctx),
        value(f"datagen_{kind_name}_positive_rate", pos / len(o), "ratio", **ctx),
        value(f"datagen_{kind_name}_positives_per_cpu_s", pos / cpu, "1/s", **ctx),
        value(f"datagen_{kind_name}_trials_per_label", trials / len(o), "ratio", **ctx),
    ]
    for outcome in Outcome:
        share = float((o == outcome).mean())
        results.append(value(f"datagen_{kind_name}_share_{outcome.name.lower()}", share, "ratio", **ctx))
    for phase, seconds in phases.items():
        results.append(value(f"datagen_{kind_name}_{phase.removesuffix('_s')}_cpu_ms_per_scene",
                             1e3 * seconds / scenes, "ms", **ctx))
    pools: dict[tuple[int, int], dict] = {}  # (workers, scenes a worker) -> run_datagen's summary
    for w in workers:
        for per_worker in pool_scenes:
            n = per_worker * w * config.grasps_per_scene
            with tempfile.TemporaryDirectory() as out, stdout_to_stderr():
                summary = run_datagen(replace(config, grasps=n, workers=w, out=out))
            pools[w, per_worker] = summary
            results.append(value(f"datagen_{kind_name}_pool_grasps_per_s", summary["grasps_per_s"], "1/s",
                                 scenes=summary["scenes"], grasps=summary["grasps"], objects=objects,
                                 workers=w, tsdf=tsdf))
    for per_worker in pool_scenes:
        for w in workers[1:]:
            ratio = pools[w, per_worker]["grasps_per_s"] / pools[workers[0], per_worker]["grasps_per_s"]
            results.append(value(f"datagen_{kind_name}_pool_{w}_vs_{workers[0]}_ratio", ratio, "ratio",
                                 objects=objects, workers=f"{w} vs {workers[0]}", tsdf=tsdf,
                                 scenes=f"{per_worker} a worker"))
    if len(pool_scenes) == 2 and workers:
        running = {}
        for w in workers:
            short, long = pools[w, min(pool_scenes)], pools[w, max(pool_scenes)]
            extra_s = long["wall_s"] - short["wall_s"]
            if extra_s <= 0:  # the longer pool was not slower: no rate to take from the difference
                print(f"bench_datagen: {w} workers' {max(pool_scenes)}-scene pool took no longer than the "
                      f"{min(pool_scenes)}-scene one; no running rate (use lengths further apart)", file=sys.stderr)
                return results
            running[w] = (long["grasps"] - short["grasps"]) / extra_s
            fixed = short["wall_s"] - short["grasps"] / running[w]
            results.append(value(f"datagen_{kind_name}_pool_running_grasps_per_s", running[w], "1/s",
                                 objects=objects, workers=w, tsdf=tsdf))
            results.append(value(f"datagen_{kind_name}_pool_fixed_s", fixed, "s", objects=objects, workers=w,
                                 tsdf=tsdf))
        for w in workers[1:]:
            results.append(value(f"datagen_{kind_name}_pool_running_{w}_vs_{workers[0]}_ratio",
                                 running[w] / running[workers[0]], "ratio", objects=objects,
                                 workers=f"{w} vs {workers[0]}", tsdf=tsdf))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=6, help="scenes per kind (default 6)")
    parser.add_argument("--kinds", nargs="+", default=["packed", "pile"],
                        choices=["packed", "pile"])
    parser.add_argument("--objects", default="train",
                        help="object set of packed scenes (default train)")
    parser.add_argument("--pile-objects", default=None,
                        help="object set of pile scenes (default: --objects)")
    parser.add_argument("--vgn", action="store_true",
                        help="also run each kind on VGN's train meshes and print the ratio")
    parser.add_argument("--workers", type=int, nargs="+", default=[],
                        help="also time run_datagen with W workers (several: one pool each, ratios to the first)")
    parser.add_argument("--single", action="store_true",
                        help="also label the same scenes by one trial per candidate, for the robust labels' cost")
    parser.add_argument("--pool-scenes", type=int, nargs="+", default=[4],
                        help="scenes per worker of the --workers run (default 4; more spread its startup thinner); "
                             "two lengths also give the running rate and the fixed cost")
    parser.add_argument("--tsdf", default="warp", choices=["warp", "numpy"],
                        help="TSDF backend (numpy where Warp is not installed)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    args = parser.parse_args()
    if len(args.pool_scenes) > 2 or len(set(args.pool_scenes)) < len(args.pool_scenes) or min(args.pool_scenes) < 1:
        parser.error(f"--pool-scenes {' '.join(map(str, args.pool_scenes))}: give one length, or two different "
                     "ones (e.g. 8 24), each >= 1")

    if args.tsdf == "warp":
        import warp as wp

        wp.config.log_level = wp.LOG_WARNING  # keep stdout for the table or JSON lines
        wp.config.quiet = True
    results = []
    for kind in args.kinds:
        objects = args.objects if kind == "packed" else (args.pile_objects or args.objects)
        base = bench_kind(kind, objects, args.scenes, args.workers, args.tsdf, pool_scenes=tuple(args.pool_scenes))
        results += base
        if args.single:
            single = bench_kind(kind, objects, args.scenes, [], args.tsdf, f"{kind}_single", robust=False)
            results += single
            rate = {r["name"]: r["value"] for r in base + single}
            results.append(value(f"datagen_{kind}_robust_vs_single_grasps_per_cpu_s_ratio",
                                 rate[f"datagen_{kind}_grasps_per_cpu_s"] / rate[f"datagen_{kind}_single_grasps_per_cpu_s"],
                                 "ratio", objects=objects))
        if args.vgn:
            vgn = bench_kind(kind, f"vgn:{kind}/train", args.scenes, args.workers, args.tsdf, f"{kind}_vgn",
                             tuple(args.pool_scenes))
            results += vgn
            rate = {r["name"]: r["value"] for r in base + vgn}
            key = "grasps_per_cpu_s"
            results.append(value(f"datagen_{kind}_vgn_vs_base_{key}_ratio",
                                 rate[f"datagen_{kind}_vgn_{key}"] / rate[f"datagen_{kind}_{key}"],
                                 "ratio", objects=f"vgn:{kind}/train vs {objects}"))
    context = machine()
    for r in results:
        r.update({k: v for k, v in context.items() if k not in r})
    emit(results, args.json, NOTES)
    if not args.json:
        print(f"\n{context['cpu']}, {context['cpus']} cpus, python {context['python']}")


if __name__ == "__main__":
    main()
