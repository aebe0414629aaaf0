"""The closed loop shared by simulation and hardware: policy updates, the camera controller in
between, what one episode records, and the observer protocol the loop calls.

It talks to the arm only through :class:`~nbv_mj.robot.interface.Robot`, so the simulated and
the real episode run the same search. An :class:`EpisodeObserver` (pictures, videos,
recordings: :mod:`nbv_mj.viz` implements them) learns what it shows from the
:class:`~nbv_mj.policies.policy.SearchStart` and each decision's
:class:`~nbv_mj.policies.policy.UpdateTrace`, never from the policy. Importing this module loads
neither torch nor Warp nor mink, so observers import it freely.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from nbv_mj.planning.controller import StallMonitor, camera_twist
from nbv_mj.robot.interface import DepthFrame, Robot

if TYPE_CHECKING:  # typing only: the loop drives whichever policy it is given
    from nbv_mj.policies.config import PolicyConfig
    from nbv_mj.policies.policy import Decision, Policy, SearchStart
    from nbv_mj.robot.ik import PoseIK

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


class EpisodeObserver:
    """The hook an episode calls: started, after every policy update, and finished. Override
    the events you need; every one is a no-op here, so an episode without an observer (the
    default, ``None``) pays nothing."""

    def started(self, robot: Robot, start: SearchStart) -> None:
        """The policy is activated on its target box; the search starts now."""

    def updated(self, frame: DepthFrame, decision: Decision) -> None:
        """One policy update ran on ``frame`` and answered ``decision`` (``decision.trace``:
        what it saw, None when it detected nothing)."""

    def grasp_step(self, step: str) -> None:
        """One step of the grasp motion has run (``pre-grasp``, ``approach``, ``close``,
        ``lift``: :data:`~nbv_mj.robot.grasp_execution.GRASP_STEPS`)."""

    def finished(self, result: EpisodeResult, decision: Decision | None) -> None:
        """The episode ended; ``result`` is final, ``decision`` the search's last (None when a
        stop came before the search ended)."""


class Observers(EpisodeObserver):
    """Several observers in order, as one."""

    def __init__(self, *observers: EpisodeObserver) -> None:
        self.observers = observers

    def started(self, robot, start) -> None:
        for o in self.observers:
            o.started(robot, start)

    def updated(self, frame, decision) -> None:
        for o in self.observers:
            o.updated(frame, decision)

    def grasp_step(self, step) -> None:
        for o in self.observers:
            o.grasp_step(step)

    def finished(self, result, decision) -> None:
        for o in self.observers:
            o.finished(result, decision)


@lru_cache(maxsize=1)
def robot_only_ik() -> PoseIK:
    """Pose IK on the bare Panda model (no scene), shared by the policy and grasp planning."""
    from nbv_mj.robot import panda
    from nbv_mj.robot.ik import PoseIK

    model = panda.panda_spec().compile()
    return PoseIK(model, panda.TCP_SITE, list(panda.ARM_JOINTS), panda.HOME)


def stage_summary(result: EpisodeResult) -> dict[str, dict[str, float]]:
    """Median and max wall-clock ms per stage over the updates that computed something."""
    update_ms = [u for u in result.update_ms if u]  # updates that only kept moving computed nothing
    stages = sorted({k for u in update_ms for k in u})
    return {s: {"median": float(np.median([u.get(s, 0.0) for u in update_ms])),
                "max": float(np.max([u.get(s, 0.0) for u in update_ms]))} for s in stages}


def search(robot: Robot, policy: Policy, config: PolicyConfig, result: EpisodeResult,
           observer: EpisodeObserver | None = None,
           prepare: Callable[[DepthFrame], DepthFrame] | None = None) -> Decision:
    """The closed loop: a policy update per period, the camera controller in between; a view the
    camera stalls on is dropped and the next update replans.

    ``prepare`` turns each depth frame into what the policy sees (in simulation the protocol's
    depth quantum); default the frame as it comes. Each update's timings and camera position
    are appended to ``result``.
    """
    ctrl = config.controller
    stall = StallMonitor(ctrl)
    period, tick = 1.0 / config.policy_rate, 1.0 / ctrl.control_rate
    t_start = robot.time()
    while True:
        frame = robot.depth_frame()
        if prepare is not None:
            frame = prepare(frame)
        decision = policy.update(frame, robot.joint_state().position)
        if observer is not None:
            observer.updated(frame, decision)
        result.update_ms.append(decision.timings)
        result.camera_path.append(frame.T_base_cam[:3, 3].tolist())
        if decision.action != "move":
            return decision
        if robot.time() - t_start > config.max_search_time:
            return policy.conclude(decision.grasp, "search time limit", robot.joint_state().position)
        next_update = robot.time() + period
        while robot.time() < next_update - 1e-9:
            T_base_cam = robot.camera_pose()
            if stall.stalled(robot.time(), T_base_cam[:3, 3], decision.goal[:3, 3]):
                policy.drop_view(decision.goal)
                break
            twist = camera_twist(T_base_cam, decision.goal, policy.sphere, ctrl)
            robot.command_camera_twist(twist, min(tick, next_update - robot.time()))
