"""What an episode's picture needs, collected update by update (works on hardware too)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nbv_mj.geometry import Intrinsics
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.viz.observer import EpisodeObserver


@dataclass
class UpdateRecord:
    """One policy update: when, from where, what it saw of the target and what it decided."""

    time: float
    T_base_cam: np.ndarray
    action: str
    target_quality: float  # the detector's best target grasp at any quality (nan: no detection, or none)
    selected_quality: float | None  # the quality of the target grasp with a motion plan, if any
    chosen_gain: float | None  # nbv: the gain of the view it moves to
    reason: str


@dataclass
class EpisodeLog(EpisodeObserver):
    """Records for :mod:`nbv_mj.viz.figure`; ``best_target`` is filled at the end of a search
    that found no target grasp: the detector's best on the target at any quality.

    Each detecting update costs one more VGN pass here (:func:`best_target_grasp`), to show how
    far below the threshold the target was: for pictures, not for timing runs.
    """

    records: list[UpdateRecord] = field(default_factory=list)
    bbox: tuple[np.ndarray, np.ndarray] | None = None
    detection_threshold: float = 0.0
    stable_threshold: float = 0.0
    intrinsics: Intrinsics | None = None  # of the depth frames
    first_depth: np.ndarray | None = None
    last_depth: np.ndarray | None = None
    candidates: np.ndarray | None = None  # (K, 3) view positions
    gains: np.ndarray | None = None  # the last computed gain of each candidate
    chosen_view: int | None = None
    best_target: Grasp | None = None
    final_grasp: Grasp | None = None
    outcome: str = ""
    reason: str = ""

    def started(self, robot, policy) -> None:
        m = policy.map
        self.bbox = (m.bbox_min.copy(), m.bbox_max.copy())
        self.detection_threshold = policy.config.detection.threshold
        self.stable_threshold = policy.config.quality_threshold
        self._policy = policy

    def updated(self, frame, policy, decision) -> None:
        if self.first_depth is None:
            self.first_depth, self.intrinsics = frame.depth, frame.intrinsics
        self.last_depth = frame.depth
        trace = policy.trace
        fresh = trace is not None and trace is not getattr(self, "_last_trace", None)
        self._last_trace = trace
        chosen_gain = None
        if fresh and trace.view_gains is not None:
            self.candidates = policy.candidates[:, :3, 3].copy()
            self.gains, self.chosen_view = trace.view_gains, trace.chosen_view
            chosen_gain = float(trace.view_gains[trace.chosen_view])
        selected = decision.grasp.grasp.quality if decision.grasp is not None else None
        best = best_target_grasp(policy) if fresh else None
        target_quality = best.quality if best is not None else float("nan")
        self.records.append(UpdateRecord(frame.stamp, frame.T_base_cam.copy(), decision.action, target_quality,
                                         selected, chosen_gain, decision.reason))

    def finished(self, result, decision) -> None:
        self.outcome, self.reason = result.outcome, result.reason
        if decision is not None and decision.grasp is not None:
            self.final_grasp = decision.grasp.grasp
        else:
            self.best_target = best_target_grasp(self._policy)


def target_voxels(policy) -> tuple[slice, slice, slice]:
    """The TSDF voxels whose centres lie in the target box."""
    lo, hi = policy.map.bbox_task
    size = policy.config.voxel_size
    n = policy.map.tsdf.resolution
    a = np.clip(np.ceil(lo / size - 0.5), 0, n - 1).astype(int)
    b = np.clip(np.floor(hi / size - 0.5), 0, n - 1).astype(int)
    return tuple(slice(i, j + 1) for i, j in zip(a, b))


def target_max_quality(policy, quality: np.ndarray) -> float:
    """The highest smoothed quality in the target box: how close the target is to a grasp."""
    box = quality[target_voxels(policy)]
    return float(box.max()) if box.size else float("nan")


def best_target_grasp(policy) -> Grasp | None:
    """The detector's best grasp with both fingertips in the target box, whatever its quality.

    One extra VGN pass with the threshold at 0: what the search had, to show against the
    threshold when it stopped without a grasp. Without NMS, since a better grasp beside the
    box would suppress every grasp in it.
    """
    m, d = policy.map, policy.detection
    config = DetectionConfig(threshold=0.0, sigma=d.sigma, nms_window=1)
    grasps = policy.vgn.detect(m.tsdf.values, m.tsdf.weights, m.T_base_task, policy.config.voxel_size, config)
    return next((g for g in grasps if policy.selector.fingertips_in_box(g)), None)
