"""Projective TSDF fusion and surface extraction in plain numpy, without Warp.

The rule of ``kernels.tsdf`` spelled out step by step, on all voxels at once. It is the
reference the tests check the Warp kernels against (identical weights, values within 1e-5)
and the TSDF of machines without Warp (``nbv-mj datagen --tsdf numpy``), so this module
imports no Warp.
"""

from __future__ import annotations

import numpy as np

from nbv_mj.geometry import Intrinsics, invert


def integrate(values: np.ndarray, weights: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
              T_task_cam: np.ndarray, voxel_size: float, truncation: float,
              max_weight: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """One projective TSDF update of all voxels at once; returns new float32 ``(values, weights)``."""
    shape = np.shape(values)
    values = np.array(values, dtype=np.float32).ravel()  # flat: boolean masks index 1-D arrays fastest
    weights = np.array(weights, dtype=np.float32).ravel()
    T = invert(T_task_cam)
    px, py, pz = np.ix_(*((np.arange(n) + 0.5) * voxel_size for n in shape))  # voxel centres
    # R_cam_task @ p + t summed in the kernels' order, so that nearest-pixel rounding agrees.
    R, t = T[:3, :3], T[:3, 3]
    x, y, z = ((R[r, 0] * px + R[r, 1] * py + t[r] + R[r, 2] * pz).ravel() for r in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1.0 / z
        u = np.floor(intrinsics.fx * x * inv_z + intrinsics.cx + 0.5)
        v = np.floor(intrinsics.fy * y * inv_z + intrinsics.cy + 0.5)
    height, width = depth.shape
    seen = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    d = np.zeros(len(z))
    d[seen] = depth[v[seen].astype(int), u[seen].astype(int)]
    with np.errstate(invalid="ignore"):
        measured = seen & (d > 0) & (d <= intrinsics.far)  # 0, NaN, inf and beyond far: nothing
        sdf = d - z
        update = measured & (sdf >= -truncation)  # far behind the surface: occluded, untouched
    tsdf = np.minimum(sdf[update] / truncation, 1.0)
    w = weights[update].astype(np.float64)
    values[update] = (values[update].astype(np.float64) * w + tsdf) / (w + 1.0)
    weights[update] = np.minimum(w + 1.0, max_weight)
    return values.reshape(shape), weights.reshape(shape)


def surface_points(values: np.ndarray, weights: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """Surface points where the TSDF changes sign between two observed neighbouring voxels.

    For each axis-aligned pair ``(p, q = p + e_a)`` of observed voxels with ``v_p > 0 >= v_q`` or
    ``v_p <= 0 < v_q``, the point is the linear zero crossing between their centres. The normal is
    the normalized central-difference gradient of the values, interpolated to the point; it
    points towards free space. Unobserved neighbours enter the gradient as 0, so normals at the
    edge of the observed region are rough; where the gradient vanishes the pair's axis is used.

    Returns:
        ``(points, normals)``, both (M, 3) float64, points in the task frame.
    """
    v = np.asarray(values, dtype=np.float64)
    observed = np.asarray(weights) > 0
    grad = np.stack(np.gradient(v, voxel_size), axis=-1)
    points, normals = [], []
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        vp, vq = v[tuple(lo)], v[tuple(hi)]
        pair = observed[tuple(lo)] & observed[tuple(hi)] & ((vp > 0) != (vq > 0))
        idx = np.argwhere(pair)
        a, b = vp[pair], vq[pair]
        t = a / (a - b)
        centre = (idx + 0.5) * voxel_size
        centre[:, axis] += t * voxel_size
        q_idx = idx.copy()
        q_idx[:, axis] += 1
        g = (1 - t)[:, None] * grad[tuple(idx.T)] + t[:, None] * grad[tuple(q_idx.T)]
        fallback = np.zeros_like(g)
        fallback[:, axis] = np.where(a > 0, -1.0, 1.0)  # values fall from p to q when a > 0
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        g = np.where(norm > 1e-12, g / np.maximum(norm, 1e-12), fallback)
        points.append(centre)
        normals.append(g)
    return np.concatenate(points), np.concatenate(normals)


class NumpyTSDF:
    """A cubic TSDF like :class:`~nbv_mj.kernels.tsdf.TSDFVolume` (same arguments, same grids),
    fused by :func:`integrate` in numpy."""

    def __init__(self, size: float = 0.3, resolution: int = 40, truncation_voxels: float = 4.0,
                 max_weight: float = np.inf) -> None:
        self.voxel_size = size / resolution
        self.truncation = truncation_voxels * self.voxel_size
        self.max_weight = max_weight
        self.values = np.zeros((resolution,) * 3, np.float32)
        self.weights = np.zeros((resolution,) * 3, np.float32)

    def integrate(self, depth: np.ndarray, intrinsics: Intrinsics, T_task_cam: np.ndarray) -> None:
        """Fuse one depth image (H, W) in metres taken from camera pose ``T_task_cam``."""
        self.values, self.weights = integrate(self.values, self.weights, depth, intrinsics, T_task_cam,
                                              self.voxel_size, self.truncation, self.max_weight)

    def surface_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Zero crossings of the observed TSDF: (M, 3) task-frame points and unit normals."""
        return surface_points(self.values, self.weights, self.voxel_size)
