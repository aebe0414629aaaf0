"""The overlay shapes: a box's twelve edges and the open gripper's outline at a TCP pose."""

import numpy as np

from nbv_mj.viz.shapes import box_edges, gripper_outline


def test_box_edges_and_gripper_outline():
    lines = box_edges(np.zeros(3), np.array([1.0, 2.0, 3.0]))
    points = np.vstack(lines)
    assert np.allclose(points.min(0), 0) and np.allclose(points.max(0), [1, 2, 3])
    assert sum(len(line) - 1 for line in lines) == 12  # every edge once
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.2]
    fingers, wrist = gripper_outline(T, 0.06)
    assert np.allclose(fingers[0], [0.47, 0, 0.2]) and np.allclose(fingers[-1], [0.53, 0, 0.2])  # the tips
    assert wrist[:, 2].max() < 0.2  # behind the TCP, against the approach (+z)
