"""The TSDF check of a grasp's approach: the open hand against the observed map."""

import numpy as np
import pytest
import warp as wp

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import make_pose
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.policies.config import SelectionConfig
from nbv_mj.policies.hand_clearance import hand_enters_map, open_hand_points
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.policies.selection import GraspSelector
from nbv_mj.robot.grasp_execution import approach_poses

N, VOXEL = 40, 0.0075
TRUNCATION = 4 * VOXEL
DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) pointing down, fingers closing along x


@pytest.fixture
def make_selector(height_limited_ik):
    """``make_selector(config)``: selection around a 6 cm box at (0.5, 0, 0.03) in the paper's 30 cm
    map, every pose reachable."""

    def make(config: SelectionConfig) -> GraspSelector:
        scene_map = SceneMap(0.3, N, 0.05)
        scene_map.reset(np.array([0.47, -0.03, 0.0]), np.array([0.53, 0.03, 0.06]))
        return GraspSelector(config, scene_map, height_limited_ik(1.0))

    return make


def _grid_with_block(lo_voxel, hi_voxel, observed=True):
    """Free observed space with one solid block whose band is observed negative."""
    values = np.ones((N, N, N), np.float32)
    weights = np.ones((N, N, N), np.float32)
    sl = tuple(slice(a, b) for a, b in zip(lo_voxel, hi_voxel))
    values[sl] = -1.0
    if not observed:
        weights[sl] = 0.0
    return values, weights


def test_open_hand_points_cover_fingers_and_palm():
    pts = open_hand_points()
    # The fingers reach the TCP's plane at x = +-4..5 cm; the palm sits ~6-10 cm behind it and
    # spans about 20 cm along the closing axis.
    assert pts[:, 2].max() == pytest.approx(0.0, abs=0.015)
    assert pts[:, 2].min() < -0.08
    assert pts[:, 0].min() < -0.08 and pts[:, 0].max() > 0.08
    near_tips = pts[pts[:, 2] > -0.02]
    assert np.all(np.abs(near_tips[:, 0]) > 0.03)  # nothing between the open fingers


def test_a_block_beside_the_target_blocks_the_palm_only_where_observed():
    # Grasp 5 cm above the floor at the grid centre; a block 6-9 cm beside it along the
    # closing axis and up to 12 cm high: the fingers clear it, the 20 cm palm does not.
    T = make_pose(DOWN, [0.15, 0.15, 0.05])
    poses = approach_poses(T, 0.06, 4)
    lo, hi = (int(0.21 / VOXEL), 14, 0), (int(0.24 / VOXEL), 26, int(0.12 / VOXEL))
    assert hand_enters_map(*_grid_with_block(lo, hi), VOXEL, TRUNCATION, poses, 0.015)
    assert not hand_enters_map(*_grid_with_block(lo, hi, observed=False), VOXEL, TRUNCATION, poses, 0.015)
    far = approach_poses(make_pose(DOWN, [0.05, 0.05, 0.05]), 0.06, 4)
    assert not hand_enters_map(*_grid_with_block((30, 30, 0), (40, 40, 10)), VOXEL, TRUNCATION, far, 0.015)


def test_approach_poses_run_from_the_pregrasp_to_the_grasp():
    poses = approach_poses(make_pose(DOWN, [0.1, 0.1, 0.05]), 0.06, 4)
    assert poses.shape == (5, 4, 4)
    assert poses[0, 2, 3] == pytest.approx(0.11) and poses[-1, 2, 3] == pytest.approx(0.05)


def test_depth_must_lie_inside_the_truncation_band():
    values, weights = _grid_with_block((0, 0, 0), (1, 1, 1))
    with pytest.raises(ConfigError, match="truncation"):
        hand_enters_map(values, weights, VOXEL, TRUNCATION, np.eye(4)[None], 0.05)


def test_selection_skips_a_grasp_whose_hand_enters_the_map(make_selector):
    selector = make_selector(SelectionConfig(map_collision_depth=0.015))
    T_base_task = selector.map.T_base_task
    # Observed solid block on the +x side of the box, tall enough for the palm to hit.
    values, weights = _grid_with_block((int(0.21 / VOXEL), 14, 0), (int(0.24 / VOXEL), 26, 20))
    wp.copy(selector.map.tsdf.values_wp, wp.array(values, dtype=wp.float32, device="cpu"))
    wp.copy(selector.map.tsdf.weights_wp, wp.array(weights, dtype=wp.float32, device="cpu"))

    def grasp(R, quality):
        T_task = make_pose(R, [0.15, 0.15, 0.03 + 0.05])
        return Grasp(T_task, T_base_task @ T_task, 0.04, quality, (20, 20, 10))

    along_x = grasp(DOWN, 0.97)  # palm reaches across the block
    along_y = grasp(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), 0.91)  # palm along y
    chosen = selector.select([along_x, along_y], np.zeros(7))
    assert chosen is not None and chosen.grasp.quality == 0.91
    assert make_selector(SelectionConfig()).hand_blocked(along_x.T_task_tcp) is False


def test_a_collision_depth_the_tsdf_cannot_see_is_refused_up_front(make_selector):
    with pytest.raises(ConfigError, match="map_collision_depth"):
        SelectionConfig(map_collision_depth=-0.01)
    with pytest.raises(ConfigError, match="truncation"):  # 4 voxels = 3 cm
        make_selector(SelectionConfig(map_collision_depth=0.05))


def test_the_hand_sweep_is_refused_by_a_wall_beside_the_target_seen_or_unseen():
    # A thin wall 3 cm beside the grasp, along the closing axis, 10 cm high: the open fingers
    # (4 cm out) sweep through it from the pre-grasp down; turned by 90 deg they clear it.
    T = make_pose(DOWN, [0.15, 0.15, 0.05])
    wall = (int(0.18 / VOXEL), 0, 0), (int(0.19 / VOXEL) + 1, N, int(0.10 / VOXEL))
    turned = make_pose(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), [0.15, 0.15, 0.05])
    seen, unseen = _grid_with_block(*wall), _grid_with_block(*wall, observed=False)
    for grid, unknown_blocks in ((seen, False), (unseen, True)):
        assert hand_enters_map(*grid, VOXEL, TRUNCATION, approach_poses(T, 0.06, 4), 0.005,
                               unknown_blocks=unknown_blocks)
    assert not hand_enters_map(*seen, VOXEL, TRUNCATION, approach_poses(turned, 0.06, 4), 0.005)
    assert not hand_enters_map(*unseen, VOXEL, TRUNCATION, approach_poses(T, 0.06, 4), 0.005)


def test_the_joint_path_to_the_pregrasp_is_checked_against_the_map(make_selector):
    # A stand-in forward kinematics moving the hand along x through an observed wall, far above
    # the target: the approach itself is free, the way to its pre-grasp is not.
    selector = make_selector(SelectionConfig(map_collision_depth=0.005))
    values, weights = _grid_with_block((10, 0, 25), (12, N, N))  # a wall across x at 7.5-9 cm, z > 19 cm
    origin = selector.map.T_base_task[:3, 3]
    selector.ik.forward = lambda q: make_pose(DOWN, origin + [q[0], 0.15, 0.25])
    grids = (values, weights)
    assert selector.path_blocked(np.array([0.02] * 7), np.array([0.25] * 7), grids)
    assert not selector.path_blocked(np.array([0.2] * 7), np.array([0.28] * 7), grids)  # the palm spans +-10 cm
    assert not make_selector(SelectionConfig()).path_blocked(np.zeros(7), np.ones(7))
