"""One simulated trial: scene, target, closed-loop search on the simulated clock, grasp, outcome."""

from __future__ import annotations

from collections.abc import Callable

from nbv_mj.experiments.protocol import CameraSettings
from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import EpisodeObserver, EpisodeResult, robot_only_ik, search
from nbv_mj.policies.policy import Decision, make_policy
from nbv_mj.robot.grasp_execution import (
    GraspExecutionConfig,
    GraspMotionError,
    execute_grasp,
    judge_grasp,
)
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.simulation import ArmCollisionChecker, Simulation
from nbv_mj.sim.targets import select_target, target_box


def run_episode(scene: Scene, models: dict[str, ObjectModel], policy_name: str, config: PolicyConfig,
                vgn: VGN, grasp_config: GraspExecutionConfig = GraspExecutionConfig(),
                observer: EpisodeObserver | None = None, camera: CameraSettings = CameraSettings()) -> EpisodeResult:
    """Run one trial in simulation and classify its outcome (paper Sec. IV).

    ``observer`` (default none) sees the start, every update and the end, e.g. to record them.
    A scene whose target breaks an invariant raises :class:`~nbv_mj.sim.targets.SceneInvariantError`
    before the observer sees anything, so the caller can draw another.
    ``camera``: the wrist camera's intrinsics and depth quantum (the protocol's).
    ``grasp_config.physics`` is the arm world's physics as well as its grasp force and lift.
    """
    sim = Simulation(scene, models, camera.intrinsics, physics=grasp_config.physics)
    robot = SimRobot(sim, control_rate=config.controller.control_rate)
    try:
        target = scene.target or select_target(sim, robot.camera).name
        bbox_min, bbox_max = target_box(sim, target)
        ik = robot_only_ik()
        policy = make_policy(policy_name, config, vgn, ik, grasp_config)
        start = policy.activate(bbox_min, bbox_max, robot.camera_mount(), robot.joint_state().position)
        result = EpisodeResult(target, "aborted", "", 0, 0, 0.0, 0.0)
        t0 = robot.time()
        if observer is not None:
            observer.started(robot, start)
        decision = search(robot, policy, config, result, observer, camera.quantised)
        result.search_s = robot.time() - t0
        result.views, result.updates = policy.views, policy.updates
        if decision.action == "grasp":
            result.outcome, result.reason = _grasp(sim, robot, decision, target, grasp_config,
                                                   observer.grasp_step if observer is not None else None)
            result.grasp_pose = decision.grasp.T_base_tcp.tolist()
        else:
            result.reason = decision.reason
        result.total_s = robot.time() - t0
        if observer is not None:
            observer.finished(result, decision)
        return result
    finally:
        robot.camera.close()


def _grasp(sim: Simulation, robot: SimRobot, decision: Decision, target: str,
           config: GraspExecutionConfig, after_step: Callable[[str], None] | None) -> tuple[str, str]:
    grasp = decision.grasp
    # The policy chose a grasp with a kinematic plan. As in the authors' code, a trial has no
    # motion plan when no path reaches the pre-grasp, here when the pre-grasp itself collides
    # with the true scene; the straight approach after it is not checked but run, and the
    # physics judges it (docs/protocol.md, "No motion plan").
    if not ArmCollisionChecker(sim).free(grasp.plan.to_pregrasp_q):
        return "no_motion_plan", "pre-grasp in collision"
    z_before = sim.object_pose(target)[0][2]
    try:
        width = execute_grasp(robot, grasp.plan, grasp.width, config, after_step)
    except GraspMotionError as err:
        return "no_motion_plan", str(err)
    lifted = sim.object_pose(target)[0][2] - z_before
    verdict = judge_grasp(lifted, width, sim.held_by_fingers(target), config)
    return ("succeeded" if verdict.success else "failed"), verdict.reason
