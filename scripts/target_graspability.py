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

    MUJOCO_GL=egl .venv/bin/python scripts/target_graspability.py --trials 100 \
        --out docs/results/target_graspability.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from nbv_mj.experiments.runner import trial_seed
from nbv_mj.geometry import look_at
from nbv_mj.grasping.datagen import CAMERA, DatagenConfig, camera_hook, fuse_views, label_candidates
from nbv_mj.grasping.grasp_trial import GraspWorld, Outcome
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import TargetChoice, select_target
from nbv_mj.sim.workspace import WORKSPACE
from nbv_mj.robot.sim_robot import SimRobot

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


def target_trials(scene_kind: str, seed: int, candidates: int) -> dict:
    """Label ``candidates`` free-hand grasps on the target of one scene."""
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
    _, _, outcomes, _ = label_candidates(world, points[on_target], normals[on_target], rng, config)
    return {"seed": seed, "target": target.name, "size": (target.bbox_max - target.bbox_min).round(4).tolist(),
            "candidates": int(len(outcomes)), "successes": int((outcomes == Outcome.SUCCESS).sum()),
            "target_lifts": len(lifted_target),
            "target_lift_tilts_deg": sorted(round(t, 1) for t in lifted_target)}


def _count_target_lifts(world: GraspWorld, target: str) -> list[float]:
    """Make ``world.trial`` record each success that lifted ``target`` (not a neighbour), as the
    tilt of its approach from straight down in degrees (0 = top-down, 90 = from the side)."""
    index = world.object_names.index(target)
    body, rest_z = world.object_bodies[index], world.rest_positions[index, 2]
    lifts: list[float] = []
    trial = world.trial

    def recording_trial(T_world_tcp):
        result = trial(T_world_tcp)
        if result.success and world.data.xpos[body, 2] - rest_z > 0.5 * world.config.lift_height:
            lifts.append(float(np.degrees(np.arccos(np.clip(-T_world_tcp[2, 2], -1.0, 1.0)))))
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
    args = parser.parse_args()
    rows = [target_trials(args.scene, trial_seed(args.seed, t), args.candidates)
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{np.sum(graspable)} of {args.trials} targets graspable by at least one of "
          f"{args.candidates} free-hand candidates -> {args.out}")


if __name__ == "__main__":
    main()
