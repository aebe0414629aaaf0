"""One episode on the real robot: the search loop of simulation and grasp execution, on hardware.

The target box comes from the operator (``--bbox``/``--bbox-file``), and success is judged from
the gripper: the fingers still hold something (opening above the minimum) after the lift.
"""

from __future__ import annotations

import numpy as np

from nbv_mj.grasping.detection import VGN
from nbv_mj.hardware import Interrupted, SafetyStop
from nbv_mj.hardware.robot import FrankaRobot
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import EpisodeObserver, EpisodeResult, robot_only_ik, search
from nbv_mj.policies.policy import make_policy
from nbv_mj.robot.grasp_execution import GraspExecutionConfig, execute_grasp


def run_hardware_episode(robot: FrankaRobot, bbox_min: np.ndarray, bbox_max: np.ndarray, policy_name: str,
                         config: PolicyConfig, vgn: VGN,
                         grasp_config: GraspExecutionConfig = GraspExecutionConfig(),
                         observer: EpisodeObserver | None = None) -> tuple[EpisodeResult, bool]:
    """Search and grasp once; any safety stop ends the episode as ``aborted`` with its reason.

    ``observer`` (default none) sees the start, every update and the end, as in simulation.

    Returns the result and whether the operator asked to stop (Ctrl-C, SIGTERM or a "no" at the
    confirmation prompt), in which case no further episode should start.
    """
    ik = robot_only_ik()
    policy = make_policy(policy_name, config, vgn, ik, grasp_config)
    result = EpisodeResult("target", "aborted", "", 0, 0, 0.0, 0.0)
    robot.require_confirmation()
    t0 = robot.time()
    stop_requested = False
    decision = None  # stays None if a stop comes before the search ends
    try:
        with robot.guard(f"{policy_name} episode"):
            start = policy.activate(bbox_min, bbox_max, robot.camera_mount(), robot.joint_state().position)
            if observer is not None:
                observer.started(robot, start)
            decision = search(robot, policy, config, result, observer)
            result.search_s = robot.time() - t0
            result.views, result.updates = policy.views, policy.updates
            if decision.action != "grasp":
                result.reason = decision.reason
            else:
                result.grasp_pose = decision.grasp.T_base_tcp.tolist()
                execute_grasp(robot, decision.grasp.plan, decision.grasp.width, grasp_config,
                              observer.grasp_step if observer is not None else None)
                width = robot.gripper_width()
                held = width > grasp_config.min_width
                result.outcome = "succeeded" if held else "failed"
                result.reason = f"width after lift {width:.4f} m"
    except Interrupted as stop:
        result.outcome, result.reason, stop_requested = "aborted", f"interrupted: {stop}", True
    except SafetyStop as stop:
        result.outcome, result.reason = "aborted", f"safety stop: {stop}"
        robot.recover()
    result.total_s = robot.time() - t0
    if observer is not None:
        observer.finished(result, decision)
    return result, stop_requested
