"""3D line shapes for drawing: a box's edges and a parallel-jaw gripper's outline (base frame)."""

from __future__ import annotations

import numpy as np

# Panda hand proportions (m): finger length, and how far the palm sits behind the TCP.
FINGER_LENGTH = 0.045
PALM_DEPTH = 0.03


def box_edges(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """The 12 edges of the axis-aligned box ``[lo, hi]`` as 6 polylines: two rectangles, four pillars."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corner = [[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]], [lo[0], lo[1]]]
    bottom = np.array([[x, y, lo[2]] for x, y in corner])
    top = np.array([[x, y, hi[2]] for x, y in corner])
    pillars = [np.array([[x, y, lo[2]], [x, y, hi[2]]]) for x, y in corner[:4]]
    return [bottom, top, *pillars]


def gripper_outline(T_base_tcp: np.ndarray, width: float) -> list[np.ndarray]:
    """Two fingers opened to ``width``, the palm joining them and the wrist behind it.

    TCP convention: z is the approach, x the closing direction, the origin between the fingertips.
    """
    half = max(float(width), 0.01) / 2.0
    finger_base = -FINGER_LENGTH
    local = [
        np.array([[-half, 0, 0], [-half, 0, finger_base], [half, 0, finger_base], [half, 0, 0]]),
        np.array([[0, 0, finger_base], [0, 0, finger_base - PALM_DEPTH]]),
    ]
    T = np.asarray(T_base_tcp, float)
    return [pts @ T[:3, :3].T + T[:3, 3] for pts in local]
