"""The next-best-view policy (paper Sec. III) and the three baselines (Sec. IV-C).

A policy is stepped by the episode loop at the policy rate: each :meth:`Policy.update` gets the
latest depth frame and answers with a :class:`Decision` (keep moving towards a camera goal,
grasp, or abort). Between updates the camera controller tracks the goal.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import invert
from nbv_mj.grasping.detection import VGN, Detection, PendingDetection, QualityGrid
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.kernels.information_gain import rear_side_gain
from nbv_mj.kernels.tsdf import TSDFVolume
from nbv_mj.planning.views import ViewSphere
from nbv_mj.policies.config import POLICIES, PolicyConfig
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.policies.selection import GraspSelector, PlannedGrasp
from nbv_mj.policies.stopping import QualityHistory, stop_rule
from nbv_mj.robot.grasp_execution import GraspExecutionConfig
from nbv_mj.robot.ik import PoseIK
from nbv_mj.robot.interface import DepthFrame


def _roll(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


_ROLLS = tuple(_roll(a) for a in (0.0, np.pi, np.pi / 2, -np.pi / 2))


class StageTimer:
    """Wall-clock milliseconds per named stage of one policy update."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._t0 = time.perf_counter()
        self._last = self._t0

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self._last) * 1e3
        self._last = now

    def finish(self) -> dict[str, float]:
        self.ms["total"] = (time.perf_counter() - self._t0) * 1e3
        return self.ms


@dataclass(frozen=True)
class SearchStart:
    """What observers learn when a search starts: the target box (base frame), the map's task
    frame and voxel size, the detection threshold and the stable-grasp test's epsilon."""

    bbox_min: np.ndarray
    bbox_max: np.ndarray
    T_base_task: np.ndarray
    voxel_size: float
    detection_threshold: float
    stable_threshold: float

    @property
    def bbox_task(self) -> tuple[np.ndarray, np.ndarray]:
        """The target box in the task frame."""
        t = self.T_base_task[:3, 3]
        return self.bbox_min - t, self.bbox_max - t


@dataclass(eq=False)
class UpdateTrace:
    """What one detecting update saw: everything an episode's pictures and recordings show of
    it, so that they never read the policy. Built from references, so for free; what costs
    something is computed on first use."""

    grasps: list[Grasp]  # VGN's detections above the threshold, best first, on any object
    grid: QualityGrid  # the smoothed quality and the surface mask of this update's detection
    _detection: Detection
    _target_rule: Callable[[Grasp], bool]  # the run's on-target rule
    _target_voxels: tuple[slice, slice, slice]  # the voxels whose centres lie in the target box
    _search_voxels: tuple[slice, slice, slice]  # those a TCP on the target can lie in
    _map: TSDFVolume
    view_positions: np.ndarray | None = None  # nbv: (K, 3) the view candidates it scored
    view_gains: np.ndarray | None = None  # nbv: the gain of each
    chosen_view: int | None = None  # nbv: the index of the view of highest utility

    @property
    def target_quality(self) -> float:
        """The highest smoothed quality in the target box: how close the target is to a grasp."""
        box = self.grid.smoothed[self._target_voxels]
        return float(box.max()) if box.size else float("nan")

    @functools.cached_property
    def best_target(self) -> Grasp | None:
        """The best grasp on the target by the run's rule at any quality, from this update's VGN
        pass (:meth:`Detection.best_where`): what the search had, to show against the threshold."""
        return self._detection.best_where(self._target_rule, self._search_voxels)

    def copy_map(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the TSDF's (values, weights) as this update left them: call it while
        handling this update, since the map moves on."""
        return self._map.values.copy(), self._map.weights.copy()


@dataclass
class Decision:
    """What the policy wants next; ``goal`` is the base-frame camera pose to fly to for
    ``move`` (the view as scored, roll included); ``trace`` is what this update saw (None when
    it detected nothing)."""

    action: Literal["move", "grasp", "abort"]
    goal: np.ndarray | None = None
    grasp: PlannedGrasp | None = None
    reason: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    trace: UpdateTrace | None = None


class Policy:
    """Shared episode state: the map, VGN, grasp selection, the view sphere and the update count."""

    name = "policy"

    def __init__(self, config: PolicyConfig, vgn: VGN, ik: PoseIK,
                 grasp_config: GraspExecutionConfig = GraspExecutionConfig()) -> None:
        self.config = config
        self.vgn = vgn
        self.map = SceneMap(config.tsdf_size, config.tsdf_resolution, config.task_floor_offset, config.device)
        self.selector = GraspSelector(config.selection, self.map, ik, grasp_config)
        self.detection = config.detection
        self.ik = ik
        self.views = 0  # fused frames, the paper's "views"
        self.updates = 0
        self.sphere: ViewSphere | None = None
        self.T_tcp_cam = np.eye(4)

    def activate(self, bbox_min: np.ndarray, bbox_max: np.ndarray, T_tcp_cam: np.ndarray,
                 q: np.ndarray) -> SearchStart:
        """Start an episode for the target box (base frame); ``T_tcp_cam`` is the camera mount.
        Returns what the episode's observers learn of it."""
        self.map.reset(bbox_min, bbox_max)
        self.selector.reset()
        self.sphere = ViewSphere.around(bbox_min, bbox_max, self.config.min_view_distance)
        self.T_tcp_cam = np.asarray(T_tcp_cam, dtype=np.float64)
        self.views = self.updates = 0
        cfg, m = self.config, self.map
        return SearchStart(m.bbox_min.copy(), m.bbox_max.copy(), m.T_base_task.copy(), cfg.voxel_size,
                           cfg.detection.threshold, cfg.quality_threshold)

    def reachable(self, T_base_cam: np.ndarray, q_seed: np.ndarray) -> bool:
        return self.ik.solve(T_base_cam @ invert(self.T_tcp_cam), q_seed).reachable

    def integrate(self, frame: DepthFrame) -> None:
        self.map.integrate(frame)
        self.views += 1

    def update(self, frame: DepthFrame, q: np.ndarray) -> Decision:
        raise NotImplementedError

    def drop_view(self, goal: np.ndarray) -> None:
        """The camera stalled on its way to ``goal`` (a move decision's): never head there again."""
        raise NotImplementedError

    def _start_detection(self) -> PendingDetection:
        """Begin detecting in the map (on a GPU the host goes on while it runs)."""
        m = self.map  # zero-copy torch views of the TSDF: on a GPU the grid never leaves the device
        return self.vgn.start_detection(m.tsdf.values_torch(), m.tsdf.weights_torch(), m.T_base_task,
                                        self.config.voxel_size, self.detection)

    def _detect_best(self, q: np.ndarray, timer: StageTimer,
                     pending: PendingDetection | None = None) -> tuple[PlannedGrasp | None, UpdateTrace]:
        """Detect in the map (finishing ``pending``, the map's detection begun by
        :meth:`_start_detection`, where given) and select the best target grasp; the trace of
        what was seen."""
        m = self.map
        detection = (pending or self._start_detection()).result()
        timer.lap("vgn")
        best = self.selector.select(detection.grasps, q)
        timer.lap("select")
        trace = UpdateTrace(detection.grasps, detection.quality, detection, self.selector.target_rule(),
                            m.box_voxels(), m.box_voxels(self.config.selection.bbox_margin), m.tsdf)
        return best, trace

    def conclude(self, best: PlannedGrasp | None, reason: str, q: np.ndarray, timer: StageTimer | None = None,
                 trace: UpdateTrace | None = None) -> Decision:
        """Stop searching: grasp the best grasp if there is one, from joints ``q`` by way of its
        entry where it has one (:meth:`GraspSelector.entered`, timed as ``select`` on ``timer``,
        the update's, or a new one outside an update), else abort."""
        timer = timer or StageTimer()
        if best is None:
            return Decision("abort", reason=f"no grasp on the target ({reason})", timings=timer.finish(), trace=trace)
        grasp = self.selector.entered(best, q)
        timer.lap("select")
        return Decision("grasp", grasp=grasp, reason=reason, timings=timer.finish(), trace=trace)


class NextBestViewPolicy(Policy):
    """Closed-loop NBV: fuse, detect, score the 16 views by rear-side IG, stop when stable.

    One update, whichever stop rule (``config.stopping``, :func:`stop_rule`) says when: before
    the new frame is fused, after its detection, or after the best view's gain.
    """

    name = "nbv"

    def activate(self, bbox_min, bbox_max, T_tcp_cam, q) -> SearchStart:
        start = super().activate(bbox_min, bbox_max, T_tcp_cam, q)
        self.stopping = stop_rule(self.config)
        self.history = QualityHistory(self.config.window)
        self.best: PlannedGrasp | None = None  # the last update's best grasp
        # The box is fixed during an episode, so the candidates and their IK are too. Each view
        # keeps the image up of the camera now (the least roll on the way there); one whose
        # roll the arm cannot reach is tried rolled about its optical axis: the camera sees the
        # same box from the same place. The controller flies each view with its roll.
        up = -(self.ik.forward(q) @ self.T_tcp_cam)[:3, 1]
        candidates = self.sphere.candidates(self.config.view_thetas_deg, self.config.view_azimuths, up)
        reachable = (self._reachable_roll(T, q) for T in candidates)
        self.candidates = np.array([T for T in reachable if T is not None]).reshape(-1, 4, 4)
        return start

    def _reachable_roll(self, T_base_cam: np.ndarray, q: np.ndarray) -> np.ndarray | None:
        for roll in _ROLLS:
            T = T_base_cam @ roll
            if self.reachable(T, q):
                return T
        return None

    def update(self, frame: DepthFrame, q: np.ndarray) -> Decision:
        timer = StageTimer()
        self.updates += 1
        rule = self.stopping
        reason = rule.before_frame(self.history, self.best, self.views)
        if reason is not None:
            return self.conclude(self.best, reason, q, timer)
        self.integrate(frame)
        timer.lap("tsdf")
        # The views' gains read only the map, not the detection: on a GPU the host scores them
        # while the detection's graph runs instead of waiting for it. An update that stops at
        # the detection leaves them unused (one per episode, at its end).
        pending = self._start_detection()
        timer.lap("vgn")
        gains = self._gains(self.candidates) if len(self.candidates) else None
        timer.lap("ig")
        self.best, trace = self._detect_best(q, timer, pending)
        self.history.push(rule.history_grid(trace.grid))
        reason = rule.after_detection(self.history, self.best, self.views)
        if reason is None and gains is None:
            reason = "no reachable view candidate"
        if reason is None:
            i, gain = self._next_view(trace, gains)
            reason = rule.after_gain(self.views, gain)
        if reason is not None:
            return self.conclude(self.best, reason, q, timer, trace)
        return Decision("move", goal=self.candidates[i], grasp=self.best, timings=timer.finish(), trace=trace)

    def _next_view(self, trace: UpdateTrace, gains: np.ndarray) -> tuple[int, float]:
        """Index and gain of the view of highest utility among the candidates of ``gains``: the
        normalised gain minus the paper's constant cost, so the view of highest gain (the first
        of equal ones)."""
        i = int(np.argmax(gains))
        trace.view_positions = self.candidates[:, :3, 3].copy()
        trace.view_gains, trace.chosen_view = gains, i
        return i, float(gains[i])

    def drop_view(self, goal: np.ndarray) -> None:
        keep = np.linalg.norm(self.candidates[:, :3, 3] - goal[:3, 3], axis=1) > 1e-9
        self.candidates = self.candidates[keep]

    def _gains(self, candidates: np.ndarray) -> np.ndarray:
        """The rear-side gain of each of the (K, 4, 4) base-frame camera poses ``candidates``."""
        m = self.map
        T_task_cams = invert(m.T_base_task)[None] @ candidates
        lo, hi = m.bbox_task
        intr = self.frame_intrinsics
        return rear_side_gain(m.tsdf.values_wp, m.tsdf.weights_wp, self.config.voxel_size, T_task_cams, intr,
                              self.config.ig_downsample, lo, hi, (intr.near, self.config.ig_max_range),
                              band=np.inf if self.config.ig_band is None else self.config.ig_band)

    def integrate(self, frame: DepthFrame) -> None:
        self.frame_intrinsics = frame.intrinsics
        super().integrate(frame)


class InitialViewPolicy(Policy):
    """Detect grasps from the single initial image and execute the best one."""

    name = "initial-view"

    def update(self, frame: DepthFrame, q: np.ndarray) -> Decision:
        timer = StageTimer()
        self.integrate(frame)
        self.updates += 1
        timer.lap("tsdf")
        best, trace = self._detect_best(q, timer)
        return self.conclude(best, "single view", q, timer, trace)


class TopViewPolicy(Policy):
    """Move to the top of the view sphere, then detect from there.

    ``top-view`` fuses only the image taken at the top; ``top-trajectory`` fuses one image per
    policy update on the way up as well.
    """

    def __init__(self, config: PolicyConfig, vgn: VGN, ik: PoseIK, integrate_on_the_way: bool,
                 grasp_config: GraspExecutionConfig = GraspExecutionConfig()) -> None:
        super().__init__(config, vgn, ik, grasp_config)
        self.integrate_on_the_way = integrate_on_the_way
        self.name = "top-trajectory" if integrate_on_the_way else "top-view"

    def activate(self, bbox_min, bbox_max, T_tcp_cam, q) -> SearchStart:
        start = super().activate(bbox_min, bbox_max, T_tcp_cam, q)
        self.goal = self.sphere.top()
        self.goal_reachable = self.reachable(self.goal, q)
        return start

    def drop_view(self, goal: np.ndarray) -> None:
        self.goal_reachable = False  # the only view: the next update aborts

    def update(self, frame: DepthFrame, q: np.ndarray) -> Decision:
        timer = StageTimer()
        self.updates += 1
        if not self.goal_reachable:
            return Decision("abort", reason="top view unreachable", timings=timer.finish())
        # No update budget here: the episode's max_search_time ends a top view never reached.
        arrived = np.linalg.norm(frame.T_base_cam[:3, 3] - self.goal[:3, 3]) < self.config.top_view_tolerance
        if not (self.integrate_on_the_way or arrived):
            return Decision("move", goal=self.goal)  # no perception: no compute to record
        self.integrate(frame)
        timer.lap("tsdf")
        if not arrived:
            return Decision("move", goal=self.goal, timings=timer.finish())
        best, trace = self._detect_best(q, timer)
        return self.conclude(best, "top view reached", q, timer, trace)


def make_policy(name: str, config: PolicyConfig, vgn: VGN, ik: PoseIK,
                grasp_config: GraspExecutionConfig = GraspExecutionConfig()) -> Policy:
    """Build a policy by its CLI name; ``grasp_config`` is the motion its grasps must allow."""
    if name == "nbv":
        return NextBestViewPolicy(config, vgn, ik, grasp_config)
    if name == "initial-view":
        return InitialViewPolicy(config, vgn, ik, grasp_config)
    if name in ("top-view", "top-trajectory"):
        return TopViewPolicy(config, vgn, ik, name == "top-trajectory", grasp_config)
    raise ConfigError(f"unknown policy {name!r}; choose one of {list(POLICIES)}")
