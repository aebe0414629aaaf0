"""Grasp execution through the robot interface: pre-grasp, straight approach, close, lift.

Planning is kinematic: IK for the pre-grasp, the approach, the grasp and the lifted pose, and
for the entry, the approach axis behind the pre-grasp that the arm passes on its way there. A
grasp that cannot be reached is reported as ``no_motion_plan``, never as a failed grasp, as in
the paper; so is a motion step the robot refuses to run (:class:`GraspMotionError`) and, in
simulation, a pre-grasp that collides with the scene.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from nbv_mj.errors import NbvError
from nbv_mj.geometry import check_rigid, make_pose
from nbv_mj.physics import PhysicsConfig
from nbv_mj.robot.ik import PoseIK
from nbv_mj.robot.interface import Robot
from nbv_mj.robot.panda import MAX_WIDTH


MAX_BRANCH_STEP = 0.35  # rad: neighbouring poses of a straight motion further apart left the IK branch


@dataclass(frozen=True)
class GraspExecutionConfig:
    """Paper defaults: 6 cm pre-grasp offset along the approach axis; the grasp force and the
    lift are ``physics``'s, the same the data generation's grasp trials use."""

    pregrasp_offset: float = 0.06
    # m: the arm reaches the pre-grasp along the approach axis from this much farther back
    # (:func:`plan_entry`), so that the wrist turns far from the objects (ours: the authors'
    # MoveIt plans around the map instead)
    entry_offset: float = 0.1
    approach_steps: int = 4
    min_width: float = 0.002
    approach_speed_scale: float = 0.2
    physics: PhysicsConfig = PhysicsConfig()

    @property
    def lift_height(self) -> float:
        return self.physics.lift_height

    @property
    def grasp_force(self) -> float:
        return self.physics.grasp_force


@dataclass(frozen=True)
class GraspPlan:
    """Joint configurations of a reachable grasp: pre-grasp, approach points, grasp, lifted."""

    pregrasp_q: np.ndarray
    approach_q: np.ndarray  # (approach_steps + 1, 7), from pre-grasp to grasp
    lift_q: np.ndarray
    # (approach_steps, 7) from ``plan_entry``, farthest first; None: straight to the pre-grasp
    entry_q: np.ndarray | None = None

    @property
    def to_pregrasp_q(self) -> np.ndarray:
        """(M, 7): the waypoints from wherever the arm is to the pre-grasp, the entry first."""
        return np.vstack([self.pregrasp_q] if self.entry_q is None else [*self.entry_q, self.pregrasp_q])


class GraspMotionError(NbvError):
    """A step of a planned grasp motion could not be run; the message names the step and why."""


def approach_poses(T_grasp: np.ndarray, pregrasp_offset: float, steps: int) -> np.ndarray:
    """(steps + 1, 4, 4) TCP poses of the straight approach, from the pre-grasp
    (``pregrasp_offset`` back along the approach axis z) to the grasp, in ``T_grasp``'s frame."""
    poses = np.repeat(np.asarray(T_grasp, dtype=np.float64)[None], steps + 1, axis=0)
    back = np.linspace(1.0, 0.0, steps + 1)[:, None] * pregrasp_offset
    poses[:, :3, 3] -= back * poses[:, :3, 2]
    return poses


def plan_grasp(ik: PoseIK, T_base_grasp: np.ndarray, seed_q: np.ndarray,
               config: GraspExecutionConfig = GraspExecutionConfig()) -> GraspPlan | None:
    """IK for every pose of the grasp motion, each from the previous pose's solution and the
    first from ``seed_q``; ``None`` means there is no motion plan."""
    plan = _plan_or_failure(ik, T_base_grasp, seed_q, config)
    return None if isinstance(plan, str) else plan


def replan_grasp(ik: PoseIK, T_base_grasp: np.ndarray, previous: GraspPlan,
                 config: GraspExecutionConfig = GraspExecutionConfig()) -> GraspPlan | None:
    """:func:`plan_grasp` with each pose solved from ``previous``'s solution for the same pose:
    for nearly the grasp ``previous`` was planned for, this costs no Gauss-Newton steps where
    those joints still meet the IK tolerance, and keeps the plan in their IK branch."""
    plan = _plan_or_failure(ik, T_base_grasp, previous, config)
    return None if isinstance(plan, str) else plan


def grasp_plan_failure(ik: PoseIK, T_base_grasp: np.ndarray, seed_q: np.ndarray,
                       config: GraspExecutionConfig = GraspExecutionConfig()) -> str | None:
    """Why :func:`plan_grasp` (without a collision check) finds no plan: ``"pre-grasp"`` or
    ``"approach"`` (a pose without an IK solution), ``"branch"`` (the approach leaves its IK
    branch) or ``"lift"``; ``None`` when it finds one."""
    plan = _plan_or_failure(ik, T_base_grasp, seed_q, config)
    return plan if isinstance(plan, str) else None


def _plan_or_failure(ik: PoseIK, T_base_grasp: np.ndarray, start: np.ndarray | GraspPlan,
                     config: GraspExecutionConfig) -> GraspPlan | str:
    """The plan, or why there is none; ``start`` is the first pose's IK seed (each later pose
    starts from the one before), or a plan to warm-start every pose from."""
    T = check_rigid(T_base_grasp, "grasp pose")
    poses = approach_poses(T, config.pregrasp_offset, config.approach_steps)
    warm_start = start if isinstance(start, GraspPlan) else None
    qs = []
    seed = None if warm_start else np.asarray(start, dtype=np.float64)
    for i, pose in enumerate(poses):
        # The poses are built from the checked grasp pose, and every seed but a cold start's
        # first is an IK solution: only that one needs the checks.
        pose_seed = seed if warm_start is None else warm_start.approach_q[i]
        solve = ik.solve if warm_start is None and i == 0 else ik.solve_checked
        result = solve(pose, pose_seed)
        if not result.reachable:
            return "pre-grasp" if i == 0 else "approach"
        qs.append(result.q)
        seed = result.q
    approach_q = np.array(qs)
    # A straight Cartesian approach needs neighbouring IK solutions in the same branch.
    if np.max(np.abs(np.diff(approach_q, axis=0))) > MAX_BRANCH_STEP:
        return "branch"
    lift_seed = approach_q[-1] if warm_start is None else warm_start.lift_q
    lift = ik.solve_checked(make_pose(T[:3, :3], T[:3, 3] + [0.0, 0.0, config.lift_height]), lift_seed)
    if not lift.reachable:
        return "lift"
    return GraspPlan(approach_q[0], approach_q, lift.q)


def plan_entry(ik: PoseIK, T_base_grasp: np.ndarray, plan: GraspPlan,
               config: GraspExecutionConfig = GraspExecutionConfig()) -> np.ndarray | None:
    """The entry of ``plan`` (the grasp's): joints on the approach axis from ``entry_offset``
    behind the pre-grasp up to it, in ``approach_steps`` steps, farthest first. Each is solved
    from its neighbour nearer the pre-grasp and held to the approach's IK branch, so that the
    joint path through them runs along the axis; None where a pose has no solution there."""
    T_pregrasp = approach_poses(check_rigid(T_base_grasp, "grasp pose"), config.pregrasp_offset, 1)[0]
    poses = approach_poses(T_pregrasp, config.entry_offset, config.approach_steps)[:-1]
    qs = [plan.pregrasp_q]
    for pose in poses[::-1]:  # outwards from the pre-grasp
        result = ik.solve_checked(pose, qs[-1])  # built from the checked grasp pose
        if not result.reachable or np.max(np.abs(result.q - qs[-1])) > MAX_BRANCH_STEP:
            return None
        qs.append(result.q)
    return np.array(qs[:0:-1])


GRASP_STEPS = ("pre-grasp", "approach", "close", "lift")  # the motion's steps, in order


def execute_grasp(robot: Robot, plan: GraspPlan, width: float,
                  config: GraspExecutionConfig = GraspExecutionConfig(),
                  after_step: Callable[[str], None] | None = None) -> float:
    """Run the planned grasp on ``robot``: open, go to the pre-grasp, approach straight, close
    with the constant grasp force, lift in the physics' ``lift_time`` on a minimum-jerk
    profile and hold ``hold_time``, as the data generation's grasp trial lifts.

    Args:
        robot: the arm.
        plan: from :func:`plan_grasp`.
        width: the detected grasp width (m); the hand opens at least this wide, i.e. fully
            (8 cm), so an underestimated width never makes the fingers hit the object.
        config: approach speed and grasp force.
        after_step: called with each step's name of :data:`GRASP_STEPS` once it has run (a
            diagnostic's hook; None: nothing is called).

    Returns:
        The finger opening after closing (m).

    Raises:
        GraspMotionError: the robot refused a motion step (e.g. a path it cannot time).
    """
    done = after_step or (lambda step: None)
    q_now = robot.joint_state().position
    robot.open_gripper(max(MAX_WIDTH, width))
    _move(robot, "pre-grasp", np.vstack([q_now, plan.to_pregrasp_q]), 1.0)
    done("pre-grasp")
    _move(robot, "approach", plan.approach_q, config.approach_speed_scale)
    done("approach")
    closed_width = robot.grasp(config.grasp_force)
    done("close")
    # The lift of the data generation's grasp trials: the physics' time, profile and hold.
    _move(robot, "lift", np.vstack([plan.approach_q[-1], plan.lift_q]), 1.0,
          duration=config.physics.lift_time, hold=config.physics.hold_time)
    done("lift")
    return closed_width


def _move(robot: Robot, step: str, waypoints: np.ndarray, speed_scale: float, **timing) -> None:
    try:
        robot.execute_joint_trajectory(waypoints, speed_scale=speed_scale, **timing)
    except NbvError as err:
        raise GraspMotionError(f"grasp motion infeasible at the {step} step: {err}") from err


@dataclass(frozen=True)
class GraspVerdict:
    """Whether an executed grasp lifted its target, with a one-line reason for the record."""

    success: bool
    reason: str


def judge_grasp(lifted: float, width: float, held: bool,
                config: GraspExecutionConfig = GraspExecutionConfig()) -> GraspVerdict:
    """The paper's success test after the lift.

    Args:
        lifted: how far the target rose during the grasp (m).
        width: finger opening after closing (m); at or below ``config.min_width`` the fingers
            closed on nothing.
        held: the target still touches both fingers after the lift.
        config: lift height and minimum width.

    Returns:
        Success when the target rose by more than half the lift height, is held, and the
        fingers did not close on nothing.
    """
    ok = width > config.min_width and held and lifted > 0.5 * config.lift_height
    if ok:
        return GraspVerdict(True, f"lifted {lifted:.3f} m, width {width:.4f} m")
    return GraspVerdict(False, f"target rose {lifted:.3f} m, width {width:.4f} m, held={held}")
