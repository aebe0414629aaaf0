"""Does a grasp's open hand stay out of the objects the TSDF has observed?

The paper's policy ignores collisions when it picks a grasp (its Sec. V). This check looks at
what the policy already has: the fused TSDF. Points filling the boxes of the open Franka
hand's collision geoms (palm, fingers, camera mount) are placed at each pose of the straight
approach, and the grasp is refused if any point lands in an observed voxel more than
``depth`` metres behind a surface, or (``unknown_blocks``) in a voxel the camera has not
observed yet, which may hold an object's hidden side. The TSDF only knows the truncation band
behind a surface, so ``depth`` must stay below the truncation distance. The same test runs
along the joint path to the pre-grasp (:func:`site_path`), where the arm moves in joint space.
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import invert
from nbv_mj.robot import panda


@lru_cache(maxsize=4)
def open_hand_points(spacing: float = 0.0075) -> np.ndarray:
    """(P, 3) points on a ``spacing`` grid filling the open hand's collision-geom boxes, TCP frame."""
    model = panda.hand_spec().compile()
    data = mujoco.MjData(model)
    for joint in panda.FINGER_JOINTS:
        data.qpos[model.joint(joint).qposadr[0]] = panda.FINGER_MAX
    mujoco.mj_forward(model, data)
    hand = model.body(panda.HAND_BODY).id
    T_hand_world = invert(_pose(data.xmat[hand], data.xpos[hand]))
    T_tcp_world = invert(panda.T_HAND_TCP) @ T_hand_world
    clouds = []
    for g in np.flatnonzero((model.geom_contype | model.geom_conaffinity) > 0):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        axes = [np.arange(-h + min(spacing, h) / 2, h, spacing) if h > spacing / 2 else np.zeros(1)
                for h in half]
        local = centre + np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        T = T_tcp_world @ _pose(data.geom_xmat[g], data.geom_xpos[g])
        clouds.append(local @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(clouds)


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.asarray(xmat).reshape(3, 3), xpos
    return T


def site_path(forward, q_start: np.ndarray, q_end: np.ndarray, spacing: float = 0.1) -> np.ndarray:
    """(K, 4, 4) poses of ``forward(q)`` along the straight joint path from ``q_start`` to
    ``q_end`` (both ends included), at most ``spacing`` rad apart in every joint."""
    q0, q1 = np.asarray(q_start, dtype=np.float64), np.asarray(q_end, dtype=np.float64)
    steps = max(1, int(np.ceil(np.max(np.abs(q1 - q0)) / spacing)))
    return np.stack([forward(q0 + t * (q1 - q0)) for t in np.linspace(0.0, 1.0, steps + 1)])


def hand_enters_map(values: np.ndarray, weights: np.ndarray, voxel_size: float, truncation: float,
                    T_task_tcps: np.ndarray, depth: float, points: np.ndarray | None = None,
                    unknown_blocks: bool = False) -> bool:
    """True if the open hand at any of ``T_task_tcps`` reaches ``depth`` m into an observed object
    (or, with ``unknown_blocks``, into space the map has not observed).

    Args:
        values, weights: the TSDF grid (N, N, N), values in [-1, 1] of ``truncation``.
        voxel_size: edge of one voxel, m; voxel (i, j, k) spans [i, i + 1) * voxel_size in x.
        truncation: the TSDF's truncation distance, m.
        T_task_tcps: (K, 4, 4) TCP poses in the task frame.
        depth: how far behind a surface (m) a hand point may go; in (0, truncation).
        points: hand points in the TCP frame (default :func:`open_hand_points`).
        unknown_blocks: an unobserved voxel blocks as well (outside the grid never does).
    """
    if not 0.0 < depth < truncation:
        raise ConfigError(f"map collision depth must lie in (0, truncation = {truncation:.4f}) m, got {depth}")
    pts = open_hand_points() if points is None else points
    T = np.asarray(T_task_tcps, dtype=np.float64).reshape(-1, 4, 4)
    world = np.einsum("kij,pj->kpi", T[:, :3, :3], pts) + T[:, None, :3, 3]
    idx = np.floor(world.reshape(-1, 3) / voxel_size).astype(np.int64)
    n = values.shape[0]
    idx = idx[np.all((idx >= 0) & (idx < n), axis=1)]
    i, j, k = idx.T
    observed = weights[i, j, k] > 0
    inside = observed & (values[i, j, k] * truncation < -depth)
    return bool(np.any(inside | ~observed if unknown_blocks else inside))
