"""Two detectors on the validity check's reconstruction of the same scenes: would each accept
the scene, and how good is its best grasp on the target? Isolates the detector's share of a
change in `reference` acceptance, since each detector otherwise draws its own accepted scenes.

Every trial seed's first draw of `--protocol reference` is taken whether or not it would be
accepted (draws whose target breaks an invariant are skipped), fused from the check's four 45°
views into the check's workspace cube, and scored by both checkpoints. Resumable, one JSON row
per scene.

With `--execute`, the simulated arm also executes each detector's best grasp on the target
(whatever its quality) from the scene's rest state, as the clutter and label checks execute a
grasp (IK plan, pre-grasp collision check, approach, close, lift), and the row records whether
the target was lifted. The report then says how often each quality band's grasps lift the
target: whether a detector that reaches 0.9 less often has worse grasps or only lower scores.

  MUJOCO_GL=egl OMP_NUM_THREADS=1 .venv/bin/python scripts/check_quality_pair.py \
      --checkpoints shipped runs/train_v5/ft_xy12.pt --seeds 240 --shard 0/2 [--execute] --out ROWS.jsonl
  .venv/bin/python scripts/check_quality_pair.py --report ROWS.jsonl...
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _fail(message: str) -> None:
    print(f"check_quality_pair: {message}", file=sys.stderr)
    raise SystemExit(2)


def _target_or_none(sim) -> str | None:
    from nbv_mj.experiments.protocol import reference_target
    from nbv_mj.sim.targets import SceneInvariantError

    try:
        return reference_target(sim)
    except SceneInvariantError:
        return None


class TargetExecution:
    """The arm executing grasps in one reference scene, each from the scene's rest state."""

    def __init__(self, sim, target: str) -> None:
        import mujoco

        from nbv_mj.sim.robot import SimRobot

        self.sim, self.target = sim, target
        self.robot = SimRobot(sim)
        self._kind = mujoco.mjtState.mjSTATE_INTEGRATION
        self._rest = np.empty(mujoco.mj_stateSize(sim.model, self._kind))
        mujoco.mj_getState(sim.model, sim.data, self._rest, self._kind)

    def execute(self, grasp, ik) -> dict:
        """``grasp`` (None: the detector had none on the target) executed with ``ik``: ``arm``
        the outcome (``succeeded``, ``failed`` or why there is no motion plan) and ``target_held``."""
        import mujoco

        from nbv_mj.robot.grasp_execution import GraspExecutionConfig
        from nbv_mj.training.execution_agreement import arm_outcome

        if grasp is None:
            return {"arm": None, "target_held": False}
        mujoco.mj_setState(self.sim.model, self.sim.data, self._rest, self._kind)
        mujoco.mj_forward(self.sim.model, self.sim.data)
        outcome = arm_outcome(self.sim, self.robot, ik, grasp.T_base_tcp, GraspExecutionConfig())
        return {"arm": outcome, "target_held": outcome == "succeeded" and self.sim.held_by_fingers(self.target)}

    def close(self) -> None:
        self.robot.camera.close()


def score(args: argparse.Namespace) -> None:
    try:
        k, n = (int(x) for x in args.shard.split("/"))
        assert 0 <= k < n
    except (ValueError, AssertionError):
        _fail(f"--shard {args.shard!r}: use K/N with 0 <= K < N")
    import torch

    from nbv_mj.errors import NbvError
    from nbv_mj.experiments.abort_anatomy import best_target_grasp, detection_qualities, fused, on_target_test
    from nbv_mj.experiments.protocol import (check_frames, check_task_frame, draw_seed, policy_config,
                                             reference_world)
    from nbv_mj.grasping.checkpoint import checkpoint_option
    from nbv_mj.grasping.detection import VGN
    from nbv_mj.robot import panda
    from nbv_mj.robot.ik import PoseIK
    from nbv_mj.sim.object_sets import load_object_set
    from nbv_mj.sim.scenes.generate import generate_reference

    torch.set_num_threads(1)
    try:
        nets = {c: VGN(checkpoint_option(c), device="cpu") for c in args.checkpoints}
        models = load_object_set(args.objects)
    except NbvError as err:
        _fail(str(err))
    by_name = {m.name: m for m in models}
    config = policy_config("reference")
    ik = PoseIK(panda.panda_spec().compile(), panda.TCP_SITE, list(panda.ARM_JOINTS), panda.HOME) if args.execute else None
    done = {json.loads(line)["seed"] for line in args.out.read_text().splitlines()} if args.out.exists() else set()
    for seed in range(k, args.seeds, n):
        if seed in done:
            continue
        scene = generate_reference(models, draw_seed(seed, 0), args.objects)
        sim = reference_world(scene, by_name) if scene.objects else None
        target = _target_or_none(sim) if sim is not None else None
        if target is None:  # an empty draw, or its target breaks an invariant: reference draws again
            continue
        lo, hi = sim.object_bbox(target)
        on_target = on_target_test(lo, hi, config)
        T_ws = check_task_frame()
        tsdf = fused(check_frames(sim), T_ws, config)
        detections = {c: vgn.detect_with_quality(tsdf.values, tsdf.weights, T_ws, config.voxel_size, config.detection)
                      for c, vgn in nets.items()}
        row = {"seed": seed, "target": target, **{c: detection_qualities(d, on_target) for c, d in detections.items()}}
        if args.execute:
            arm = TargetExecution(sim, target)
            try:
                for c, d in detections.items():
                    row[c].update(arm.execute(best_target_grasp(d, on_target), ik))
            finally:
                arm.close()
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")


def report(paths: list[Path]) -> None:
    try:
        rows = [json.loads(line) for p in paths for line in p.read_text().splitlines() if line.strip()]
    except (OSError, json.JSONDecodeError) as err:
        _fail(f"cannot read the rows ({err}); give files this script wrote with --out")
    if not rows:
        _fail("no rows in the given files")
    detectors = [k for k in rows[0] if k not in ("seed", "target")]
    if len(detectors) != 2:
        _fail(f"the rows hold {len(detectors)} detectors, not 2; give files this script wrote with --out")
    a, b = detectors
    accepted = {c: np.array([r[c]["detected"] is not None for r in rows]) for c in (a, b)}
    best = {c: np.array([r[c]["on_target"] or 0.0 for r in rows]) for c in (a, b)}
    print(f"{len(rows)} scenes; accepted: {a} {accepted[a].sum()}, {b} {accepted[b].sum()} "
          f"(both {np.sum(accepted[a] & accepted[b])}, only {a} {np.sum(accepted[a] & ~accepted[b])}, "
          f"only {b} {np.sum(~accepted[a] & accepted[b])})")
    print(f"median best target quality: {a} {np.median(best[a]):.3f}, {b} {np.median(best[b]):.3f}; "
          f"{b} lower in {np.sum(best[b] < best[a])} scenes, higher in {np.sum(best[b] > best[a])}")
    for t in (0.5, 0.7, 0.8, 0.9):
        print(f"best target quality >= {t}: {a} {100 * np.mean(best[a] >= t):.1f} %, {b} {100 * np.mean(best[b] >= t):.1f} %")
    executed = [r for r in rows if "arm" in r[a] and "arm" in r[b]]
    if executed:
        print(f"the arm executing each detector's best target grasp, {len(executed)} scenes:")
        for c in (a, b):
            held = np.array([r[c]["target_held"] for r in executed])
            ran = np.array([r[c]["arm"] in ("succeeded", "failed") for r in executed])
            q = np.array([r[c]["on_target"] or 0.0 for r in executed])
            bands = []
            for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 0.9), (0.9, 1.01)):
                m = ran & (q >= lo) & (q < hi)
                bands.append(f"[{lo:.1f}, {min(hi, 1.0):.1f}) {held[m].sum()}/{m.sum()}")
            unplanned = sum(r[c]["arm"] not in ("succeeded", "failed", None) for r in executed)
            print(f"  {c}: target lifted in {held.sum()} scenes ({100 * held.mean():.1f} %); lifted / executed "
                  f"by quality: {', '.join(bands)}; no motion plan {unplanned}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoints", nargs=2, metavar=("A", "B"), help="two checkpoints ('shipped' allowed)")
    parser.add_argument("--objects", default="vgn:packed/test")
    parser.add_argument("--seeds", type=int, default=240, help="trial seeds 0..N-1")
    parser.add_argument("--shard", default="0/1", help="K/N: this process takes seeds K, K+N, ...")
    parser.add_argument("--execute", action="store_true",
                        help="also let the arm execute each detector's best target grasp")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--report", type=Path, nargs="+", help="summarise row files instead")
    args = parser.parse_args()
    if args.report:
        report(args.report)
    elif args.checkpoints and args.out:
        if args.checkpoints[0] == args.checkpoints[1]:
            _fail(f"--checkpoints names {args.checkpoints[0]!r} twice; give two different checkpoints")
        score(args)
    else:
        _fail("give --checkpoints A B --out ROWS.jsonl, or --report ROWS.jsonl...")


if __name__ == "__main__":
    main()
