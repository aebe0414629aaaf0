"""A short buffer of timestamped poses, to look up where the camera was when a frame was taken.

A depth frame arrives tens of milliseconds after its exposure, while the arm keeps moving;
pairing it with the pose at arrival would smear the TSDF. The driver samples the flange pose
at a fixed rate into this buffer and interpolates it at the frame's timestamp.
"""

from __future__ import annotations

import bisect
import threading
from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation

from nbv_mj.geometry import make_pose
from nbv_mj.hardware.errors import SafetyStop


def interpolate_pose(T0: np.ndarray, T1: np.ndarray, alpha: float) -> np.ndarray:
    """Pose a fraction ``alpha`` of the way from T0 to T1 (lerp translation, slerp rotation)."""
    R0 = Rotation.from_matrix(T0[:3, :3])
    delta = (R0.inv() * Rotation.from_matrix(T1[:3, :3])).as_rotvec()
    R = (R0 * Rotation.from_rotvec(alpha * delta)).as_matrix()
    return make_pose(R, (1.0 - alpha) * T0[:3, 3] + alpha * T1[:3, 3])


class PoseBuffer:
    """Thread-safe ring buffer of (stamp, 4x4 pose), stamps in seconds, non-decreasing."""

    def __init__(self, capacity: int = 400) -> None:
        self._stamps: deque[float] = deque(maxlen=capacity)
        self._poses: deque[np.ndarray] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        self._added = threading.Condition(self._lock)

    def __len__(self) -> int:
        with self._lock:
            return len(self._stamps)

    def add(self, stamp: float, pose: np.ndarray) -> None:
        """Append a sample; a stamp older than the newest is dropped (clock jitter)."""
        with self._lock:
            if self._stamps and stamp < self._stamps[-1]:
                return
            self._stamps.append(float(stamp))
            self._poses.append(np.array(pose, dtype=np.float64))
            self._added.notify_all()

    def wait_for(self, stamp: float, timeout: float) -> bool:
        """Wait up to ``timeout`` wall-clock seconds for a sample at or after ``stamp``; whether
        one is there. A frame exposed after the newest sample (the sampler's next sample is on
        its way, or its first one after a busy start) is then interpolated, not placed at an
        older pose."""
        with self._added:
            return self._added.wait_for(lambda: bool(self._stamps) and self._stamps[-1] >= stamp, timeout)

    def at(self, stamp: float, max_gap: float) -> np.ndarray:
        """Pose at ``stamp``: interpolated between the samples around it, or the nearest sample.

        Raises:
            SafetyStop: No sample lies within ``max_gap`` seconds of ``stamp`` (the pose stream
                stalled, or the camera and arm clocks disagree).
        """
        with self._lock:
            stamps, poses = list(self._stamps), list(self._poses)
        if not stamps:
            raise SafetyStop("no arm pose has been sampled yet; cannot place the depth frame")
        i = bisect.bisect_left(stamps, stamp)
        if 0 < i < len(stamps):
            t0, t1 = stamps[i - 1], stamps[i]
            if t1 - t0 <= 2 * max_gap:
                alpha = 0.0 if t1 == t0 else (stamp - t0) / (t1 - t0)
                return interpolate_pose(poses[i - 1], poses[i], alpha)
        j = min(range(max(0, i - 1), min(len(stamps), i + 1)), key=lambda k: abs(stamps[k] - stamp))
        gap = abs(stamps[j] - stamp)
        if gap > max_gap:
            raise SafetyStop(
                f"no arm pose within {max_gap * 1e3:.0f} ms of the depth frame (nearest {gap * 1e3:.0f} ms, "
                f"buffer {stamps[0]:.3f}..{stamps[-1]:.3f} s, frame {stamp:.3f} s): the pose stream stalled "
                "or the camera clock is not the host clock"
            )
        return poses[j].copy()
