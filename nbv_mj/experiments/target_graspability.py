"""Could anything have grasped the target of a trial? A free-hand and arm upper bound.

For the scene a trial posed (the same seed and redraws as ``nbv-mj run``), the target is fused
from a ring of views around it, grasp candidates are drawn at its surface exactly as datagen
draws them, and each is labelled by one free-hand trial (datagen's trial, best yaw, no robust
re-trials). A target is *free-hand graspable* when a candidate's trial lifts the target itself
(not a neighbour). Up to ``arm_tries`` of those candidates are then executed by the simulated
Panda in the experiments' arm world (IK plan, pre-grasp check, approach, close, lift), as an
episode executes its grasp: the target is *arm graspable* when one of them lifts it.

No detector, no views of the policy and no selection rule take part in that, so a target that
neither hand lifts bounds what any policy can reach on that scene. The trial itself is rerun
too (:func:`episode_record`), with the abort anatomy's observer: its best target quality before
and after each filter, and the detector's smoothed quality, on the policy's final map, at the
TCPs of the grasps that lift the target.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from nbv_mj.experiments.abort_anatomy import AbortObserver, episode_best
from nbv_mj.experiments.protocol import AcceptanceCounter, draw_seed
from nbv_mj.experiments.trial import run_posed_trial
from nbv_mj.geometry import invert, look_at, make_pose, on_sphere
from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.robot.grasp_execution import GraspExecutionConfig
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.scenes.make import make_scene
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.training.datagen import DatagenConfig, label_candidates
from nbv_mj.training.execution_agreement import arm_outcome
from nbv_mj.training.grasp_trial import GraspWorld, Outcome
from nbv_mj.training.rig import CAMERA, camera_hook, fuse_views
from nbv_mj.workspace import WORKSPACE

BOX_GROWTH = 0.01  # m: candidate surface points may lie this far outside the target's box
RING_VIEWS = 8  # around the target, plus one from straight above
RING_DISTANCE = 0.4  # m from the target's centre
RING_POLAR_DEG = 45.0
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def ring_views(centre: np.ndarray, count: int = RING_VIEWS, distance: float = RING_DISTANCE,
               polar_deg: float = RING_POLAR_DEG) -> np.ndarray:
    """(count + 1, 4, 4) camera poses looking at ``centre``: one from above, ``count`` around it."""
    theta = np.radians(polar_deg)
    eyes = [centre + [0.0, 0.0, distance]]
    eyes += [on_sphere(centre, distance, theta, phi) for phi in np.linspace(0, 2 * np.pi, count, endpoint=False)]
    # straight down, image up along +x: look_at's default up would be parallel to the view
    return np.stack([look_at(eyes[0], centre, up=(1.0, 0.0, 0.0))] + [look_at(e, centre) for e in eyes[1:]])


def target_lifts(world: GraspWorld, target: str, T_world_tcps: np.ndarray) -> np.ndarray:
    """Per pose, whether the free hand's trial there lifts ``target`` itself."""
    index = world.object_names.index(target)
    return np.array([world.trial(T).success and world.held_object() == index for T in T_world_tcps], dtype=bool)


def episode_record(protocol: str, scene_kind: str, objects: str, trial_seed: int, policy: str,
                   config: PolicyConfig, vgn: VGN, lift_poses: np.ndarray) -> dict:
    """Rerun the trial; its best target qualities over the episode (:class:`AbortObserver`'s
    ``box``, ``on_target``, ``detected`` and ``selected``) and the smoothed quality of its final
    map at each of the world-frame TCP poses ``lift_poses`` (the arm's base frame is the world's)."""
    obs = AbortObserver(config.selection)
    run_posed_trial(protocol, scene_kind, objects, trial_seed, policy, config, vgn, AcceptanceCounter(), obs)
    at_lifts: list[float] = []
    if obs.final_map is not None and len(lift_poses):
        values, weights = obs.final_map
        T_base_task = obs.start.T_base_task
        smoothed = vgn.detect_with_quality(values, weights, T_base_task, config.voxel_size,
                                           config.detection).quality.smoothed
        tcp = (invert(T_base_task)[None] @ lift_poses)[:, :3, 3] / config.voxel_size
        idx = np.clip(np.floor(tcp).astype(int), 0, smoothed.shape[0] - 1)
        at_lifts = [round(float(q), 4) for q in smoothed[idx[:, 0], idx[:, 1], idx[:, 2]]]
    return {"outcome": obs.result.outcome, "episode_best": episode_best(obs.updates), "final_map_quality_at_lifts": at_lifts}


def posed_scene(scene_kind: str, objects: str, trial_seed: int, redraws: int) -> tuple[Scene, dict[str, ObjectModel]]:
    """The scene a non-reference trial posed: its seed's, or its last redraw's
    (:func:`~nbv_mj.experiments.trial.run_posed_trial`)."""
    return make_scene(scene_kind, trial_seed if redraws == 0 else draw_seed(trial_seed, redraws), objects)


def graspability(scene: Scene, models: dict[str, ObjectModel], target: str, seed: int, candidates: int = 120,
                 arm_tries: int = 10) -> dict:
    """The row of one trial's scene and the ``target`` it chose; ``seed`` draws the candidates."""
    config = replace(DatagenConfig(scene="packed"), grasps_per_scene=candidates, robust=None)
    world = GraspWorld(scene, models, config.trial, config.intrinsics, extra_hooks=(camera_hook(config.intrinsics),),
                       physics=config.physics)
    sim = Simulation(scene, models, physics=config.physics)  # the arm's world: the policies' target box
    lo_world, hi_world = sim.object_bbox(target)
    centre = (lo_world + hi_world) / 2.0
    with DepthCamera(world.model, CAMERA, config.intrinsics) as camera:
        tsdf = fuse_views(world, camera, ring_views(centre), config.intrinsics, config.tsdf_backend)
    points, normals = tsdf.surface_points()
    lo, hi = lo_world - WORKSPACE.lower - BOX_GROWTH, hi_world - WORKSPACE.lower + BOX_GROWTH
    on_box = np.all((points >= lo) & (points <= hi), axis=1)
    rng = np.random.default_rng(seed)
    positions, rotations, outcomes, _, _ = label_candidates(world, points[on_box], normals[on_box], rng, config)
    T_world_task = make_pose(np.eye(3), WORKSPACE.lower)
    poses = np.array([T_world_task @ make_pose(R, p) for p, R in zip(positions, rotations)]).reshape(-1, 4, 4)
    success = outcomes == Outcome.SUCCESS
    lifts = np.zeros(len(poses), dtype=bool)
    lifts[success] = target_lifts(world, target, poses[success])  # a success may lift a neighbour
    tilts = np.degrees(np.arccos(np.clip(-poses[:, 2, 2], -1.0, 1.0)))
    arm = arm_attempts(sim, target, poses[lifts][:arm_tries], config)
    model = next(o.model for o in scene.objects if o.name == target)
    return {
        "target": target, "model": model, "size_m": np.round(hi_world - lo_world, 4).tolist(),
        "surface_points": int(on_box.sum()), "candidates": int(len(outcomes)),
        "free_hand_successes": int(success.sum()), "free_hand_target_lifts": int(lifts.sum()),
        "target_lift_tilts_deg": sorted(round(float(t), 1) for t in tilts[lifts]),
        "outcomes": {o.name.lower(): int((outcomes == o).sum()) for o in Outcome if (outcomes == o).any()},
        "arm": arm, "arm_target_lifts": arm.count("succeeded"), "lift_poses": poses[lifts].round(5).tolist(),
    }


def arm_attempts(sim: Simulation, target: str, T_world_tcps: np.ndarray, config: DatagenConfig) -> list[str]:
    """The arm's outcome of each grasp in ``sim``, from its state now every time; it stops at
    the first that lifts ``target`` (``arm_outcome``'s strings)."""
    if not len(T_world_tcps):
        return []
    robot = SimRobot(sim)
    ik = robot_only_ik()  # the episodes' planner
    rest = np.empty(mujoco.mj_stateSize(sim.model, _STATE))
    mujoco.mj_getState(sim.model, sim.data, rest, _STATE)
    grasp_config = GraspExecutionConfig(physics=config.physics)
    outcomes: list[str] = []
    try:
        for T in T_world_tcps:  # the arm's base frame is the world's
            mujoco.mj_setState(sim.model, sim.data, rest, _STATE)
            mujoco.mj_forward(sim.model, sim.data)
            outcomes.append(arm_outcome(sim, robot, ik, T, grasp_config, target=target))
            if outcomes[-1] == "succeeded":
                break
    finally:
        robot.camera.close()
    return outcomes

