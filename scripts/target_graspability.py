"""How often can the target of a Table II scene be grasped at all? A free-hand upper bound.

For each trial's scene (the same seeds as ``nbv-mj run --scene packed --seed S``), the target
is chosen as the policies choose it (fewest visible pixels in the initial view, or the one a
YAML scene names). Eight views
around the workspace are fused into a TSDF, grasp candidates are drawn at its surface points
inside the target's box (grown by 1 cm) exactly as datagen draws them, and each is executed
with the free-floating hand (datagen's labelling: best yaw, approach, close, lift). A target
counts as graspable when at least one candidate lifts it (a success that lifts a neighbour
does not count). The arm, its reach and the
policies' view of the scene play no part, so this bounds what any policy can reach.

With ``--checkpoint`` (a path, or ``shipped``), it also asks how well VGN ranks those
candidates: VGN runs on the same eight-view TSDF, and each candidate gets the smoothed quality
(sigma = 1, what detection thresholds) at its TCP voxel. The summary then gives the ROC AUC of
that quality for "lifts the target" over the targets' candidates, and, for reference, for "lifts
an object" over as many candidates drawn on the whole scene (datagen's own sampling).

    MUJOCO_GL=egl .venv/bin/python scripts/target_graspability.py --trials 100 \
        --out docs/results/target_graspability.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from nbv_mj.errors import InputError
from nbv_mj.experiments.runner import trial_seed
from nbv_mj.geometry import look_at
from nbv_mj.grasping.checkpoint import checkpoint_file
from nbv_mj.training.datagen import DatagenConfig, label_candidates
from nbv_mj.grasping.detection import VGN, DetectionConfig
from nbv_mj.training.grasp_trial import GraspWorld, Outcome
from nbv_mj.training.rig import CAMERA, camera_hook, fuse_views
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import TargetChoice, select_target
from nbv_mj.workspace import WORKSPACE
from nbv_mj.sim.robot import SimRobot

BOX_GROWTH = 0.01  # m: candidate points may lie this far outside the target's box


def ring_views(count: int = 8, distance: float = 0.5, polar_deg: float = 40.0) -> np.ndarray:
    """Camera poses evenly around the workspace centre, plus one from straight above."""
    centre = WORKSPACE.centre
    theta = np.radians(polar_deg)
    poses = [look_at(centre + [0.0, 0.0, distance], centre)]
    for phi in np.linspace(0.0, 2.0 * np.pi, count - 1, endpoint=False):
        eye = centre + distance * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                                            np.cos(theta)])
        poses.append(look_at(eye, centre))
    return np.stack(poses)


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Probability that a random positive outscores a random negative (ties count half); NaN
    without both classes."""
    scores, labels = np.asarray(scores, dtype=float), np.asarray(labels, dtype=bool)
    pos, neg = scores[labels], scores[~labels]
    if not len(pos) or not len(neg):
        return float("nan")
    return float((pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean())


def smoothed_quality(vgn: VGN, tsdf) -> np.ndarray:
    """VGN's smoothed quality grid (detection's sigma = 1) on a workspace TSDF."""
    return vgn.detect_with_quality(tsdf.values, tsdf.weights, np.eye(4), tsdf.voxel_size,
                                   DetectionConfig())[1]


def quality_at(smoothed: np.ndarray, voxel_size: float, positions: np.ndarray) -> list[float]:
    """``smoothed`` at the voxels of task-frame ``positions``."""
    idx = np.clip((positions / voxel_size).astype(int), 0, smoothed.shape[0] - 1)
    return [round(float(q), 4) for q in smoothed[idx[:, 0], idx[:, 1], idx[:, 2]]]


def target_trials(scene_kind: str, seed: int, candidates: int, vgn: VGN | None = None) -> dict:
    """Label ``candidates`` free-hand grasps on the target of one scene (with ``vgn``: also as
    many over the whole scene, and VGN's quality at every candidate)."""
    scene, models = make_scene(scene_kind, seed, None)
    sim = Simulation(scene, models)
    robot = SimRobot(sim)
    try:
        target = select_target(sim, robot.camera)
    finally:
        robot.camera.close()
    if scene.target is not None:  # a YAML scene names its target
        target = TargetChoice(scene.target, *sim.object_bbox(scene.target), target.visible_pixels)
    config = DatagenConfig(grasps_per_scene=candidates)
    world = GraspWorld(scene, models, config.trial, config.intrinsics,
                       extra_hooks=(camera_hook(config.intrinsics),))
    with DepthCamera(world.model, CAMERA, config.intrinsics) as camera:
        tsdf = fuse_views(world, camera, ring_views(), config.intrinsics)
    points, normals = tsdf.surface_points()
    lo = target.bbox_min - WORKSPACE.lower - BOX_GROWTH
    hi = target.bbox_max - WORKSPACE.lower + BOX_GROWTH
    on_target = np.all((points >= lo) & (points <= hi), axis=1)
    lifted_target = _count_target_lifts(world, target.name)
    rng = np.random.default_rng(seed)
    positions, _, outcomes, _ = label_candidates(world, points[on_target], normals[on_target], rng, config)
    successes = outcomes == Outcome.SUCCESS
    row = {"seed": seed, "target": target.name, "size": (target.bbox_max - target.bbox_min).round(4).tolist(),
           "candidates": int(len(outcomes)), "successes": int(successes.sum()),
           "target_lifts": sum(t is not None for t in lifted_target),
           "target_lift_tilts_deg": sorted(round(t, 1) for t in lifted_target if t is not None)}
    if vgn is not None:
        lifts = np.zeros(len(outcomes), dtype=bool)  # the recorder has one entry per success, in order
        lifts[successes] = [t is not None for t in lifted_target]
        smoothed = smoothed_quality(vgn, tsdf)
        row["target_quality"] = quality_at(smoothed, tsdf.voxel_size, positions)
        row["target_lifted"] = lifts.tolist()
        scene_positions, _, scene_outcomes, _ = label_candidates(world, points, normals, rng, config)
        row["scene_quality"] = quality_at(smoothed, tsdf.voxel_size, scene_positions)
        row["scene_lifted"] = (scene_outcomes == Outcome.SUCCESS).tolist()
    return row


def _count_target_lifts(world: GraspWorld, target: str) -> list[float | None]:
    """Make ``world.trial`` record each success: the tilt of its approach from straight down in
    degrees (0 = top-down, 90 = from the side) where it lifted ``target``, None where it lifted
    a neighbour instead."""
    index = world.object_names.index(target)
    body, rest_z = world.object_bodies[index], world.rest_positions[index, 2]
    lifts: list[float | None] = []
    trial = world.trial

    def recording_trial(T_world_tcp):
        result = trial(T_world_tcp)
        if result.success:
            lifted = world.data.xpos[body, 2] - rest_z > 0.5 * world.config.lift_height
            lifts.append(float(np.degrees(np.arccos(np.clip(-T_world_tcp[2, 2], -1.0, 1.0))))
                         if lifted else None)
        return result

    world.trial = recording_trial
    return lifts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="packed", help="packed, pile or a scene .yaml file")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="run seed, as nbv-mj run --seed")
    parser.add_argument("--candidates", type=int, default=60, help="labelled grasps per target")
    parser.add_argument("--out", type=Path, default=Path("out/target_graspability.json"))
    parser.add_argument("--checkpoint", help="also measure VGN's ranking: a checkpoint, or 'shipped'")
    args = parser.parse_args()
    try:
        vgn = None if args.checkpoint is None else VGN(checkpoint_file(args.checkpoint))
    except InputError as err:  # a missing or corrupt checkpoint: a usage error, not a traceback
        parser.error(str(err))
    rows = [target_trials(args.scene, trial_seed(args.seed, t), args.candidates, vgn)
            for t in tqdm(range(args.trials), desc="targets", unit="scene")]
    graspable = [r["target_lifts"] > 0 for r in rows]
    heights = np.array([r["size"][2] for r in rows])
    summary = {"scene": args.scene, "trials": args.trials, "candidates_per_target": args.candidates,
               "graspable_fraction": float(np.mean(graspable)),
               "target_height_median_m": float(np.median(heights)),
               "targets_under_6cm_fraction": float(np.mean(heights < 0.06)),
               "target_lift_fraction_of_candidates": float(np.sum([r["target_lifts"] for r in rows])
                                                           / max(np.sum([r["candidates"] for r in rows]), 1)),
               "rows": rows}
    if vgn is not None:
        summary["vgn_checkpoint"] = args.checkpoint
        for part, label in (("target", "target_lifted"), ("scene", "scene_lifted")):
            q = np.concatenate([r[f"{part}_quality"] for r in rows])
            y = np.concatenate([r[label] for r in rows]).astype(bool)
            summary[f"vgn_auc_{part}"] = roc_auc(q, y)
            summary[f"{part}_positive_fraction"] = float(y.mean())
            for threshold in (0.7, 0.9):
                above = q >= threshold
                summary[f"{part}_precision_at_{threshold}"] = float(y[above].mean()) if above.any() else None
                summary[f"{part}_share_at_{threshold}"] = float(above.mean())
        # What a detector with this ranking gets from a nearly complete view: the best-scored
        # candidate of each target, where it passes the policies' 0.7.
        best = [(max(r["target_quality"]), r["target_lifted"][int(np.argmax(r["target_quality"]))])
                for r in rows if r["target_quality"]]
        summary["targets_best_candidate_at_0.7"] = sum(q >= 0.7 for q, _ in best)
        summary["targets_best_candidate_at_0.7_lifts"] = sum(q >= 0.7 and lifted for q, lifted in best)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{np.sum(graspable)} of {args.trials} targets graspable by at least one of "
          f"{args.candidates} free-hand candidates -> {args.out}")
    if vgn is not None:
        print(f"VGN's ROC AUC: {summary['vgn_auc_target']:.3f} on the targets' candidates, "
              f"{summary['vgn_auc_scene']:.3f} on candidates over the whole scene")


if __name__ == "__main__":
    main()
