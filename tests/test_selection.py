"""Grasp selection: the best grasp on the target is one the arm can also approach and lift, with
steeper variants of unreachable approaches and the joint path to the pre-grasp checked against the
map; the chosen grasp enters along its approach where it can."""

import numpy as np
import pytest
import warp as wp

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import make_pose
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.policies.config import SelectionConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.policies.selection import GraspSelector
from nbv_mj.robot.ik import IKResult

BOX = np.array([0.48, -0.03, 0.0]), np.array([0.52, 0.03, 0.06])
WIDE_BOX = np.array([0.47, -0.03, 0.0]), np.array([0.53, 0.03, 0.06])  # 6 cm, for the map checks
N, VOXEL = 40, 0.0075  # the paper's 30 cm map
DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) pointing down, fingers closing along x


def _top_down_grasp(x: float, z: float, quality: float) -> Grasp:
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [x, 0.0, z])  # approach (z) points down
    return Grasp(T, T, 0.04, quality, (0, 0, 0))


# the stand-in IKs' joints are no arm's: no forward kinematics for the hand or the table check
NO_HAND_CHECK = SelectionConfig(map_collision_depth=0.0, table_depth=0.0)


def _selector(ik, config: SelectionConfig = NO_HAND_CHECK, box=BOX) -> GraspSelector:
    """Selection around the test box in the paper's 30 cm map."""
    scene_map = SceneMap(0.3, N, 0.05)
    scene_map.reset(*box)
    return GraspSelector(config, scene_map, ik)


@pytest.fixture
def make_selector(height_limited_ik):
    """``make_selector(config)``: selection around ``WIDE_BOX``, every pose reachable."""
    return lambda config: _selector(height_limited_ik(1.0), config, WIDE_BOX)


def test_selects_the_best_grasp_with_a_whole_motion_plan(height_limited_ik):
    ik = height_limited_ik(max_z=1.0)
    best, second = _top_down_grasp(0.50, 0.03, 0.97), _top_down_grasp(0.505, 0.03, 0.93)
    chosen = _selector(ik).select([best, second], np.zeros(7))
    assert chosen is not None and chosen.quality == 0.97
    # The plan runs from the pre-grasp 6 cm above down to the grasp; the lift was solved too.
    assert chosen.plan.approach_q[0][0] > chosen.plan.approach_q[-1][0]
    assert np.isclose(chosen.q[0], 0.03)
    assert any(np.isclose(p[2], 0.13) for p in ik.solved)  # lifted 10 cm


def test_rejects_a_grasp_whose_pregrasp_is_out_of_reach(height_limited_ik):
    # The grasp pose itself is reachable (z = 3 cm), its pre-grasp (9 cm) is not: the grasp
    # must not be chosen, because it could never be executed.
    chosen = _selector(height_limited_ik(max_z=0.05)).select([_top_down_grasp(0.50, 0.03, 0.97)], np.zeros(7))
    assert chosen is None


def test_a_grasp_without_an_entry_goes_to_the_pregrasp_directly(height_limited_ik):
    # The entry's farther poses (16.5 and 19 cm up) are out of reach, the rest is not: the
    # grasp is executed from its pre-grasp as selected.
    selector = _selector(height_limited_ik(max_z=0.15))
    chosen = selector.select([_top_down_grasp(0.50, 0.03, 0.97)], np.zeros(7))
    assert selector.entered(chosen, np.zeros(7)) is chosen
    np.testing.assert_array_equal(chosen.plan.to_pregrasp_q, [chosen.plan.pregrasp_q])


def test_rejects_grasps_with_a_fingertip_outside_the_box(height_limited_ik):
    off_target = _top_down_grasp(0.56, 0.03, 0.99)  # 4 cm past the box's +x face
    on_target = _top_down_grasp(0.50, 0.03, 0.91)
    chosen = _selector(height_limited_ik(max_z=1.0)).select([off_target, on_target], np.zeros(7))
    assert chosen is not None and chosen.quality == 0.91


class CountingIK:
    """The real pose IK, counting the Gauss-Newton steps of its solves."""

    def __init__(self) -> None:
        self.ik = robot_only_ik()
        self.home_q = self.ik.home_q
        self.steps = 0

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        result = self.ik.solve(T, seed)
        self.steps += result.iterations
        return result

    solve_checked = solve  # PoseIK's unchecked twin, for poses built from checked ones


def test_the_next_update_replans_its_grasp_from_the_last_plan():
    ik = CountingIK()
    selector = _selector(ik)
    grasp = _top_down_grasp(0.50, 0.03, 0.97)
    first = selector.select([grasp], ik.home_q)
    assert first is not None and ik.steps > 0
    # The arm has moved on (another seed), the grasp is the same: its last plan still fits,
    # so no IK step is taken and the joints are kept.
    ik.steps = 0
    moved = ik.home_q + 0.2
    second = selector.select([grasp], moved)
    assert ik.steps == 0
    np.testing.assert_allclose(second.plan.approach_q, first.plan.approach_q, atol=1e-12)
    # After a reset (a new episode) it is planned afresh from the seed.
    selector.reset()
    assert selector.select([grasp], moved) is not None and ik.steps > 0


class TiltLimitedIK:
    """A stand-in IK that reaches every pose whose approach is within ``max_deg`` of straight down."""

    def __init__(self, max_deg: float) -> None:
        self.max_deg = max_deg

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        tilt = np.degrees(np.arccos(np.clip(-T[2, 2], -1.0, 1.0)))
        return IKResult(np.full(7, T[2, 3]), bool(tilt < self.max_deg), 0.0, 0.0, 1)

    solve_checked = solve  # PoseIK's unchecked twin, for poses built from checked ones


def test_an_unreachable_approach_is_replaced_by_a_steeper_one(tilted_tcp_pose):
    T = tilted_tcp_pose(50.0)
    grasp = Grasp(T, T, 0.04, 0.95, (0, 0, 0))
    chosen = _selector(TiltLimitedIK(max_deg=25.0)).select([grasp], np.zeros(7))
    assert chosen is not None and np.isclose(np.degrees(np.arccos(-chosen.T_base_tcp[2, 2])), 20.0)
    assert np.allclose(chosen.T_base_tcp[:3, 3], grasp.T_base_tcp[:3, 3])
    # Off, the grasp has no plan.
    off = _selector(TiltLimitedIK(max_deg=25.0), SelectionConfig(steeper_approaches_deg=(), map_collision_depth=0.0,
                                                                 table_depth=0.0))
    assert off.select([grasp], np.zeros(7)) is None


def _load_grids(selector, values, weights):
    wp.copy(selector.map.tsdf.values_wp, wp.array(values, dtype=wp.float32, device="cpu"))
    wp.copy(selector.map.tsdf.weights_wp, wp.array(weights, dtype=wp.float32, device="cpu"))


def test_the_joint_path_to_the_pregrasp_is_checked_against_the_map(make_selector, grid_with_block):
    # An observed wall beside the target, across x: a hand that comes in along x (a stand-in
    # forward kinematics: joint 0 moves the hand along x, above the target) sweeps through it
    # on its way to the pre-grasp; the same grasp reached from the other side does not.
    selector = make_selector(SelectionConfig(map_collision_depth=0.015, table_depth=0.0))
    _load_grids(selector, *grid_with_block((10, 0, 25), (12, N, N)))  # x 7.5-9 cm, z > 19 cm
    origin = selector.map.T_base_task[:3, 3]
    selector.ik.forward_batch = lambda qs: np.stack([make_pose(DOWN, origin + [q[0], 0.15, 0.25]) for q in qs])
    assert selector.path_blocked(np.array([0.02] * 7), np.array([[0.25] * 7]))
    assert not selector.path_blocked(np.array([0.2] * 7), np.array([[0.28] * 7]))  # the palm spans +-10 cm
    # Through waypoints every leg is checked: the same ends, by way of the wall.
    assert selector.path_blocked(np.array([0.2] * 7), np.array([[0.02] * 7, [0.28] * 7]))
    assert not make_selector(NO_HAND_CHECK).path_blocked(np.zeros(7), np.ones((1, 7)))


def test_the_chosen_grasp_enters_along_its_approach_where_the_path_is_clear(make_selector, grid_with_block):
    # The stand-in IK answers a pose at height z with all joints z, and the stand-in forward
    # kinematics puts the hand at x = joint 0: the entry (11.5-19 cm above the grasp at 3 cm,
    # the pre-grasp at 9 cm) makes the hand pass x = 0.19 ... 0.09 on its way in.
    selector = make_selector(SelectionConfig(map_collision_depth=0.015, table_depth=0.0))
    origin = selector.map.T_base_task[:3, 3]
    selector.ik.forward_batch = lambda qs: np.stack([make_pose(DOWN, origin + [q[0], 0.15, 0.25]) for q in qs])
    chosen = selector.select([_top_down_grasp(0.50, 0.03, 0.97)], np.full(7, 0.3))
    assert chosen is not None and chosen.plan.entry_q is None  # select plans the straight path
    entered = selector.entered(chosen, np.full(7, 0.3))
    np.testing.assert_allclose(entered.plan.entry_q[:, 0], [0.19, 0.165, 0.14, 0.115])
    np.testing.assert_allclose(entered.plan.to_pregrasp_q[-1], chosen.plan.pregrasp_q)
    # An observed wall the hand would sweep through on the way in: the straight path stays.
    _load_grids(selector, *grid_with_block((10, 0, 25), (12, N, N)))  # x 7.5-9 cm, z > 19 cm
    assert selector.entered(chosen, np.full(7, 0.02)) is chosen


def test_a_collision_depth_the_tsdf_cannot_see_is_refused_up_front(make_selector):
    with pytest.raises(ConfigError, match="map_collision_depth"):
        SelectionConfig(map_collision_depth=-0.01)
    with pytest.raises(ConfigError, match="truncation"):  # 4 voxels = 3 cm
        make_selector(SelectionConfig(map_collision_depth=0.05, table_depth=0.0))
    with pytest.raises(ConfigError, match="table_depth"):
        SelectionConfig(table_depth=-0.001)


def test_a_grasp_whose_approach_runs_into_the_table_is_refused():
    # The real arm: a top-down grasp with its TCP 5 mm above the table puts the fingertips'
    # pads into it (they reach below the TCP); 3 cm up they clear it. The better grasp is refused.
    low, high = _top_down_grasp(0.50, 0.005, 0.97), _top_down_grasp(0.50, 0.03, 0.93)
    checked = _selector(robot_only_ik(), SelectionConfig(map_collision_depth=0.0))
    assert checked.select([low, high], robot_only_ik().home_q).quality == 0.93
    unchecked = _selector(robot_only_ik(), NO_HAND_CHECK)
    assert unchecked.select([low, high], robot_only_ik().home_q).quality == 0.97
