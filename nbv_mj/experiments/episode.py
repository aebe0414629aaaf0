"""One simulated trial: scene, target, closed-loop search on the simulated clock, grasp, outcome."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from nbv_mj.geometry import invert
from nbv_mj.experiments.protocol import CameraSettings
from nbv_mj.grasping.detection import VGN
from nbv_mj.planning.controller import ControllerConfig, StallMonitor, camera_twist
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.policy import Decision, make_policy
from nbv_mj.robot.grasp_execution import (
    GraspExecutionConfig,
    GraspMotionError,
    execute_grasp,
    judge_grasp,
)
from nbv_mj.robot.ik import PoseIK
from nbv_mj.robot.interface import Robot
from nbv_mj.sim.robot import SimRobot
from nbv_mj.robot import panda
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scene import Scene
from nbv_mj.sim.simulation import ApproachChecker, Simulation
from nbv_mj.sim.targets import select_target
from nbv_mj.workspace import WORKSPACE
from nbv_mj.viz.observer import EpisodeObserver

OUTCOMES = ("succeeded", "failed", "aborted", "no_motion_plan")


@dataclass
class EpisodeResult:
    """Everything one trial records; ``update_ms`` holds each update's per-stage wall time."""

    target: str
    outcome: str
    reason: str
    views: int
    updates: int
    search_s: float
    total_s: float
    update_ms: list[dict[str, float]] = field(default_factory=list)
    camera_path: list[list[float]] = field(default_factory=list)
    grasp_pose: list[list[float]] | None = None


@lru_cache(maxsize=1)
def robot_only_ik() -> PoseIK:
    """Pose IK on the bare Panda model (no scene), shared by the policy and grasp planning."""
    model = panda.panda_spec().compile()
    return PoseIK(model, panda.TCP_SITE, list(panda.ARM_JOINTS), panda.HOME)


def stage_summary(result: EpisodeResult) -> dict[str, dict[str, float]]:
    """Median and max wall-clock ms per stage over the updates that computed something."""
    update_ms = [u for u in result.update_ms if u]  # updates that only kept moving computed nothing
    stages = sorted({k for u in update_ms for k in u})
    return {s: {"median": float(np.median([u.get(s, 0.0) for u in update_ms])),
                "max": float(np.max([u.get(s, 0.0) for u in update_ms]))} for s in stages}


def run_episode(scene: Scene, models: dict[str, ObjectModel], policy_name: str, config: PolicyConfig,
                vgn: VGN, grasp_config: GraspExecutionConfig = GraspExecutionConfig(),
                observer: EpisodeObserver | None = None, camera: CameraSettings = CameraSettings()) -> EpisodeResult:
    """Run one trial in simulation and classify its outcome (paper Sec. IV).

    ``observer`` (default none) sees the start, every update and the end, e.g. to record them.
    ``camera``: the wrist camera's intrinsics and depth quantum (the protocol's).
    """
    sim = Simulation(scene, models, camera.intrinsics)
    robot = SimRobot(sim, control_rate=config.control_rate)
    try:
        target = scene.target or select_target(sim, robot.camera).name
        bbox_min, bbox_max = WORKSPACE.check_bbox(*sim.object_bbox(target), name=f"target {target} box")
        ik = robot_only_ik()
        policy = make_policy(policy_name, config, vgn, ik, grasp_config)
        T_tcp_cam = invert(robot.tcp_pose()) @ robot.camera_pose()
        policy.activate(bbox_min, bbox_max, T_tcp_cam, robot.joint_state().position)
        result = EpisodeResult(target, "aborted", "", 0, 0, 0.0, 0.0)
        t0 = robot.time()
        if observer is not None:
            observer.started(robot, policy)
        decision = search(robot, policy, config, result, observer, camera)
        result.search_s = robot.time() - t0
        result.views, result.updates = policy.views, policy.updates
        if decision.action == "grasp":
            result.outcome, result.reason = _grasp(sim, robot, decision, target, grasp_config)
            result.grasp_pose = decision.grasp.grasp.T_base_tcp.tolist()
        else:
            result.reason = decision.reason
        result.total_s = robot.time() - t0
        if observer is not None:
            observer.finished(result, decision)
        return result
    finally:
        robot.camera.close()


def search(robot: Robot, policy, config: PolicyConfig, result: EpisodeResult,
           observer: EpisodeObserver | None = None, camera: CameraSettings = CameraSettings()) -> Decision:
    """The closed loop: a policy update per period, the camera controller in between; a view the
    camera stalls on is dropped and the next update replans."""
    ctrl = ControllerConfig(max_linear_velocity=config.linear_velocity)
    stall = StallMonitor(ctrl)
    period, tick = 1.0 / config.policy_rate, 1.0 / config.control_rate
    t_start = robot.time()
    while True:
        frame = camera.quantised(robot.depth_frame())
        decision = policy.update(frame, robot.joint_state().position)
        if observer is not None:
            observer.updated(frame, policy, decision)
        result.update_ms.append(decision.timings)
        result.camera_path.append(frame.T_base_cam[:3, 3].tolist())
        if decision.action != "move":
            return decision
        if robot.time() - t_start > config.max_search_time:
            return policy.conclude(decision.grasp, "search time limit", {})
        next_update = robot.time() + period
        while robot.time() < next_update - 1e-9:
            T_base_cam = robot.camera_pose()
            if stall.stalled(robot.time(), T_base_cam[:3, 3], decision.goal):
                policy.drop_view(decision.goal)
                break
            twist = camera_twist(T_base_cam, decision.goal, policy.sphere, ctrl)
            robot.command_camera_twist(twist, min(tick, next_update - robot.time()))


def _grasp(sim: Simulation, robot: SimRobot, decision: Decision, target: str,
           config: GraspExecutionConfig) -> tuple[str, str]:
    grasp = decision.grasp
    # The policy chose a grasp with a kinematic plan; only the scene can block it now (the
    # paper's planner excludes such trials; the policy does not see the true geometry).
    if not ApproachChecker(sim, target)(grasp.plan.approach_q):
        return "no_motion_plan", "grasp approach in collision"
    z_before = sim.object_pose(target)[0][2]
    try:
        width = execute_grasp(robot, grasp.plan, grasp.grasp.width, config)
    except GraspMotionError as err:
        return "no_motion_plan", str(err)
    lifted = sim.object_pose(target)[0][2] - z_before
    verdict = judge_grasp(lifted, width, sim.held_by_fingers(target), config)
    return ("succeeded" if verdict.success else "failed"), verdict.reason
