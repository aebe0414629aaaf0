"""Simulator benchmark: physics steps/s (arm + objects), depth/segmentation render times, and the
time to make and free a camera's GL context (ours against mujoco.Renderer's defaults).

Usage: ``MUJOCO_GL=egl python bench/bench_sim.py [--json] [--repeats N]``. Prints a table, or
with ``--json`` one JSON object per line (``name``, ``median_ms`` or ``value``, ``unit``, context).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable

import mujoco
import numpy as np

from nbv_mj.geometry import Intrinsics
from nbv_mj.sim import world
from nbv_mj.sim.camera import DepthCamera

N_OBJECTS = 5
STEPS_PER_SAMPLE = 1000


def add_objects(spec: mujoco.MjSpec) -> None:
    """A few free boxes and cylinders resting in the workspace, like a small packed scene."""
    rng = np.random.default_rng(0)
    for i in range(N_OBJECTS):
        body = spec.worldbody.add_body(name=f"obj{i}", pos=[0.4 + 0.06 * i, rng.uniform(-0.1, 0.1), 0.05])
        body.add_freejoint()
        if i % 2:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.025, 0.045, 0], mass=0.2)
        else:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.03, 0.045], mass=0.2)


def time_ms(fn: Callable[[], object], repeats: int, warmup: int = 3) -> list[float]:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t) * 1e3)
    return samples


def run(repeats: int) -> list[dict]:
    context = {"mujoco": mujoco.__version__, "gl": os.environ.get("MUJOCO_GL", ""),
               "machine": platform.machine(), "cpus": os.cpu_count()}
    model, data = world.build_world(objects=[add_objects])
    for _ in range(500):  # settle the objects so contacts are in steady state
        mujoco.mj_step(model, data)
    scene = {"nbody": model.nbody, "ngeom": model.ngeom, "nv": model.nv, "timestep": model.opt.timestep}
    results = []

    step = time_ms(lambda: mujoco.mj_step(model, data, STEPS_PER_SAMPLE), repeats)
    per_step = statistics.median(step) / STEPS_PER_SAMPLE
    results.append({"name": "physics_step", "median_ms": per_step, "unit": "ms", **scene, **context})
    results.append({"name": "physics_steps_per_s", "value": 1e3 / per_step, "unit": "steps/s",
                    "realtime_factor": model.opt.timestep * 1e3 / per_step, **scene, **context})

    for intrinsics in (Intrinsics(), Intrinsics().downsampled(2)):
        res = f"{intrinsics.width}x{intrinsics.height}"
        with DepthCamera(model, intrinsics=intrinsics) as cam:
            for kind, fn in (("depth", cam.render_depth), ("segmentation", cam.render_segmentation)):
                samples = time_ms(lambda fn=fn: fn(data), repeats * 5)
                results.append({"name": f"render_{kind}_{res}", "median_ms": statistics.median(samples),
                                "unit": "ms", "resolution": res, "samples": len(samples), **context})
    return results + camera_context(model, repeats, context)


def camera_context(model: mujoco.MjModel, repeats: int, context: dict) -> list[dict]:
    """Make and free one 320x240 camera: DepthCamera (no shadow map, no multisampling, one scene
    slot per geom) against a mujoco.Renderer with its defaults, the baseline, in the same run.
    Every trial makes several (the scene check, the target choice, the wrist)."""
    intrinsics = Intrinsics().downsampled(2)
    makers = {"camera_make_close_depthcamera": lambda: DepthCamera(model, intrinsics=intrinsics).close(),
              "camera_make_close_renderer_defaults":
                  lambda: mujoco.Renderer(model, intrinsics.height, intrinsics.width).close()}
    medians = {name: statistics.median(time_ms(fn, repeats)) for name, fn in makers.items()}
    results = [{"name": name, "median_ms": ms, "unit": "ms", **context} for name, ms in medians.items()]
    ratio = medians["camera_make_close_renderer_defaults"] / medians["camera_make_close_depthcamera"]
    return results + [{"name": "camera_make_close_ratio", "value": ratio, "unit": "x", **context}]


def print_table(results: list[dict]) -> None:
    print(f"{'benchmark':34s} {'result':>14s}  unit")
    for r in results:
        value = r.get("median_ms", r.get("value"))
        print(f"{r['name']:34s} {value:14.4f}  {r['unit']}")
    print(f"\nmujoco {results[0]['mujoco']}, MUJOCO_GL={results[0]['gl'] or '(unset)'}, "
          f"{results[0]['nbody']} bodies / {results[0]['ngeom']} geoms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--repeats", type=int, default=7, help="timed samples per benchmark")
    args = parser.parse_args()
    results = run(max(1, args.repeats))
    if args.json:
        for r in results:
            print(json.dumps(r))
    else:
        print_table(results)


if __name__ == "__main__":
    main()
