"""The TSDF check of a grasp's approach: the open hand against the observed map."""

import numpy as np
import pytest

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import make_pose
from nbv_mj.policies.hand_clearance import hand_enters_map, open_hand_points
from nbv_mj.robot.grasp_execution import approach_poses

N, VOXEL = 40, 0.0075
TRUNCATION = 4 * VOXEL
DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) pointing down, fingers closing along x


def test_open_hand_points_cover_fingers_and_palm():
    pts = open_hand_points()
    # The fingers reach the TCP's plane at x = +-4..5 cm; the palm sits ~6-10 cm behind it and
    # spans about 20 cm along the closing axis.
    assert pts[:, 2].max() == pytest.approx(0.0, abs=0.015)
    assert pts[:, 2].min() < -0.08
    assert pts[:, 0].min() < -0.08 and pts[:, 0].max() > 0.08
    near_tips = pts[pts[:, 2] > -0.02]
    assert np.all(np.abs(near_tips[:, 0]) > 0.03)  # nothing between the open fingers


def test_a_block_beside_the_target_blocks_the_palm_only_where_observed(grid_with_block):
    # Grasp 5 cm above the floor at the grid centre; a block 6-9 cm beside it along the
    # closing axis and up to 12 cm high: the fingers clear it, the 20 cm palm does not.
    T = make_pose(DOWN, [0.15, 0.15, 0.05])
    poses = approach_poses(T, 0.06, 4)
    lo, hi = (int(0.21 / VOXEL), 14, 0), (int(0.24 / VOXEL), 26, int(0.12 / VOXEL))
    assert hand_enters_map(*grid_with_block(lo, hi), VOXEL, TRUNCATION, poses, 0.015)
    assert not hand_enters_map(*grid_with_block(lo, hi, observed=False), VOXEL, TRUNCATION, poses, 0.015)
    far = approach_poses(make_pose(DOWN, [0.05, 0.05, 0.05]), 0.06, 4)
    assert not hand_enters_map(*grid_with_block((30, 30, 0), (40, 40, 10)), VOXEL, TRUNCATION, far, 0.015)


def test_depth_must_lie_inside_the_truncation_band(grid_with_block):
    values, weights = grid_with_block((0, 0, 0), (1, 1, 1))
    with pytest.raises(ConfigError, match="truncation"):
        hand_enters_map(values, weights, VOXEL, TRUNCATION, np.eye(4)[None], 0.05)


def test_the_hand_sweep_is_refused_by_a_wall_beside_the_target_seen_or_unseen(grid_with_block):
    # A thin wall 3 cm beside the grasp, along the closing axis, 10 cm high: the open fingers
    # (4 cm out) sweep through it from the pre-grasp down; turned by 90 deg they clear it.
    T = make_pose(DOWN, [0.15, 0.15, 0.05])
    wall = (int(0.18 / VOXEL), 0, 0), (int(0.19 / VOXEL) + 1, N, int(0.10 / VOXEL))
    turned = make_pose(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), [0.15, 0.15, 0.05])
    seen, unseen = grid_with_block(*wall), grid_with_block(*wall, observed=False)
    for grid, unknown_blocks in ((seen, False), (unseen, True)):
        assert hand_enters_map(*grid, VOXEL, TRUNCATION, approach_poses(T, 0.06, 4), 0.005,
                               unknown_blocks=unknown_blocks)
    assert not hand_enters_map(*seen, VOXEL, TRUNCATION, approach_poses(turned, 0.06, 4), 0.005)
    assert not hand_enters_map(*unseen, VOXEL, TRUNCATION, approach_poses(T, 0.06, 4), 0.005)
