"""Does a hand, given as points and placed at a batch of poses, reach into a TSDF's objects?

Each point is moved into the grid's frame (on a GPU one thread per pose and point, on the CPU
one per pose) and looked up in the voxel that holds it (voxel (i, j, k) spans ``[i, i + 1) * voxel_size`` in x). A point *blocks*
when that voxel is observed (weight > 0) and its value lies more than ``depth`` metres behind
a surface (``value < -depth / truncation``); unobserved voxels and points outside the grid
never block. The answer is whether any point blocks at any pose;
``kernels.reference.hand_blocked`` spells the same rule out in numpy.

Geometry is float64 without FMA contraction, like the other kernels, so the voxel a point
falls in matches the reference's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import warp as wp

from nbv_mj.errors import InputError
from nbv_mj.kernels import _checks
from nbv_mj.kernels._readback import Readback

wp.set_module_options({"enable_backward": False, "fuse_fp": False})


@wp.func
def _rotation(poses: wp.array2d[wp.float64], pose: int) -> wp.mat33d:
    # The table's row ``pose`` holds R row by row, then t.
    P = poses
    return wp.mat33d(P[pose, 0], P[pose, 1], P[pose, 2], P[pose, 3], P[pose, 4], P[pose, 5],
                     P[pose, 6], P[pose, 7], P[pose, 8])


@wp.func
def _translation(poses: wp.array2d[wp.float64], pose: int) -> wp.vec3d:
    return wp.vec3d(poses[pose, 9], poses[pose, 10], poses[pose, 11])


@wp.func
def _blocks(
    R: wp.mat33d,
    t: wp.vec3d,
    p: wp.vec3d,
    values: wp.array3d[wp.float32],
    weights: wp.array3d[wp.float32],
    voxel_size: wp.float64,
    min_value: wp.float32,
) -> bool:
    # Does point p of the hand, placed at (R, t), block?
    x = R * p + t
    i = int(wp.floor(x[0] / voxel_size))
    j = int(wp.floor(x[1] / voxel_size))
    k = int(wp.floor(x[2] / voxel_size))
    if i < 0 or j < 0 or k < 0 or i >= values.shape[0] or j >= values.shape[1] or k >= values.shape[2]:
        return False
    return weights[i, j, k] > 0.0 and values[i, j, k] < min_value


@wp.kernel
def _count_blocking_runs(
    points: wp.array(dtype=wp.vec3d),
    poses: wp.array2d[wp.float64],
    values: wp.array3d(dtype=wp.float32),
    weights: wp.array3d(dtype=wp.float32),
    voxel_size: wp.float64,
    min_value: wp.float32,
    run: int,
    hits: wp.array(dtype=wp.int32),
):
    # One thread per pose and run of ``run`` points, stopping at the run's first blocking point.
    # A GPU takes runs of one point; the CPU, which runs the threads one after the other, one
    # run per pose, so that it builds each pose once and skips the rest of a blocked pose.
    pose, part = wp.tid()
    R = _rotation(poses, pose)
    t = _translation(poses, pose)
    for point in range(part * run, wp.min((part + 1) * run, points.shape[0])):
        if _blocks(R, t, points[point], values, weights, voxel_size, min_value):
            wp.atomic_add(hits, 0, 1)
            return


class HandClearance:
    """A hand's points on one Warp device, checked against TSDF grids on that device.

    Args:
        points: (P, 3) points filling the hand, in the frame the poses place (e.g. the TCP's).
        device: Warp device of the grids the check will read.
    """

    def __init__(self, points: npt.ArrayLike, device: Any = "cpu") -> None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.isfinite(pts).all():
            raise InputError(f"hand points must be a non-empty finite (P, 3) array, got shape {pts.shape}")
        self.device = _checks.device_of(device, {})
        self._points = wp.array(pts, dtype=wp.vec3d, device=self.device)
        self._hits = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._read_hits = Readback(self._hits)  # on CPU the array's own memory
        self._capacity = 0
        self._per_point = not self.device.is_cpu  # thread layout; both give the same answer

    def _pose_buffer(self, K: int) -> wp.array:
        # (K, 12) rows of R then t, kept across calls and grown on demand: one upload per call
        # on a GPU; on CPU written through a numpy view, no copy call.
        if K > self._capacity:
            self._capacity = max(K, 2 * self._capacity, 16)
            self._poses = wp.empty((self._capacity, 12), dtype=wp.float64, device=self.device)
        return self._poses[:K]

    def blocked(self, values: Any, weights: Any, voxel_size: float, truncation: float,
                T_grid_hands: npt.ArrayLike, depth: float) -> bool:
        """Whether the hand at any of ``T_grid_hands`` (K, 4, 4) blocks (module docstring).

        ``values``, ``weights``: the (N, N, N) grids, float32 Warp arrays on this device (zero
        copy) or numpy; values in [-1, 1] of ``truncation`` metres. ``depth`` in (0, truncation).
        """
        if not 0.0 < depth < truncation:
            raise InputError(f"hand check depth must lie in (0, truncation = {truncation:.4f}) m, got {depth}")
        values_wp = _checks.grid_array(values, "values", self.device)
        weights_wp = _checks.grid_array(weights, "weights", self.device, values_wp.shape)
        Ts = _checks.rigid_poses(T_grid_hands, "T_grid_hands")
        K = len(Ts)
        rows = np.concatenate([Ts[:, :3, :3].reshape(K, 9), Ts[:, :3, 3]], axis=1)
        poses = self._pose_buffer(K)
        if self.device.is_cpu:
            poses.numpy()[:] = rows
            self._read_hits.view[0] = 0
        else:
            poses.assign(rows)
            self._hits.zero_()
        P = self._points.shape[0]
        run = 1 if self._per_point else P
        wp.launch(_count_blocking_runs, dim=(K, P // run), device=self.device,
                  inputs=[self._points, poses, values_wp, weights_wp, float(voxel_size), float(-depth / truncation),
                          run],
                  outputs=[self._hits])
        return bool(self._read_hits()[0] > 0)
