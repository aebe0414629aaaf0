"""Grasp selection: the best grasp on the target is one the arm can also approach and lift."""

import numpy as np

from nbv_mj.geometry import make_pose
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.policies.config import PolicyConfig, SelectionConfig
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.policies.selection import GraspSelector
from nbv_mj.robot.ik import IKResult

BOX_MIN, BOX_MAX = np.array([0.48, -0.03, 0.0]), np.array([0.52, 0.03, 0.06])


def _top_down_grasp(x: float, z: float, quality: float) -> Grasp:
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [x, 0.0, z])  # approach (z) points down
    return Grasp(T, T, 0.04, quality, (0, 0, 0))


def _selector(ik, config: SelectionConfig = SelectionConfig()) -> GraspSelector:
    """Selection around the test box in the paper's 30 cm map."""
    scene_map = SceneMap(0.3, 40, 0.05)
    scene_map.reset(BOX_MIN, BOX_MAX)
    return GraspSelector(config, scene_map, ik)


def test_selects_the_best_grasp_with_a_whole_motion_plan(height_limited_ik):
    ik = height_limited_ik(max_z=1.0)
    best, second = _top_down_grasp(0.50, 0.03, 0.97), _top_down_grasp(0.505, 0.03, 0.93)
    chosen = _selector(ik).select([best, second], np.zeros(7))
    assert chosen is not None and chosen.grasp.quality == 0.97
    # The plan runs from the pre-grasp 6 cm above down to the grasp; the lift was solved too.
    assert chosen.plan.approach_q[0][0] > chosen.plan.approach_q[-1][0]
    assert np.isclose(chosen.q[0], 0.03)
    assert any(np.isclose(p[2], 0.13) for p in ik.solved)  # lifted 10 cm


def test_rejects_a_grasp_whose_pregrasp_is_out_of_reach(height_limited_ik):
    # The grasp pose itself is reachable (z = 3 cm), its pre-grasp (9 cm) is not: the grasp
    # must not be chosen, because it could never be executed.
    chosen = _selector(height_limited_ik(max_z=0.05)).select([_top_down_grasp(0.50, 0.03, 0.97)], np.zeros(7))
    assert chosen is None


def test_rejects_grasps_with_a_fingertip_outside_the_box(height_limited_ik):
    off_target = _top_down_grasp(0.56, 0.03, 0.99)  # 4 cm past the box's +x face
    on_target = _top_down_grasp(0.50, 0.03, 0.91)
    chosen = _selector(height_limited_ik(max_z=1.0)).select([off_target, on_target], np.zeros(7))
    assert chosen is not None and chosen.grasp.quality == 0.91


def test_candidates_use_the_detection_threshold_and_stability_keeps_epsilon():
    config = PolicyConfig().with_overrides(["detection.threshold=0.65"])
    assert config.detection.threshold == 0.65 and config.quality_threshold == 0.9
    assert PolicyConfig().detection.threshold == 0.7  # ours, below VGN's 0.9


def test_thresholds_outside_the_unit_interval_are_refused():
    import pytest

    from nbv_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="threshold"):
        PolicyConfig().with_overrides(["detection.threshold=1.5"])
    with pytest.raises(ConfigError, match="quality_threshold"):
        PolicyConfig().with_overrides(["quality_threshold=0"])


def test_candidates_use_the_configured_nms_window():
    import pytest

    from nbv_mj.errors import ConfigError

    assert PolicyConfig().detection.nms_window == 5
    assert PolicyConfig().with_overrides(["detection.nms_window=1"]).detection.nms_window == 1
    with pytest.raises(ConfigError, match="nms_window"):
        PolicyConfig().with_overrides(["detection.nms_window=4"])


class TiltLimitedIK:
    """A stand-in IK that reaches every pose whose approach is within ``max_deg`` of straight down."""

    def __init__(self, max_deg: float) -> None:
        self.max_deg = max_deg

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        tilt = np.degrees(np.arccos(np.clip(-T[2, 2], -1.0, 1.0)))
        return IKResult(np.full(7, T[2, 3]), bool(tilt < self.max_deg), 0.0, 0.0, 1)


def _tilted_grasp(deg: float, quality: float = 0.95) -> Grasp:
    """A grasp at the box centre, closing along y, its approach tilted ``deg`` from straight down."""
    a = np.radians(deg)
    x = np.array([0.0, 1.0, 0.0])
    z = np.array([np.sin(a), 0.0, -np.cos(a)])
    T = make_pose(np.column_stack([x, np.cross(z, x), z]), [0.50, 0.0, 0.03])
    return Grasp(T, T, 0.04, quality, (0, 0, 0))


def test_steeper_keeps_the_contacts_and_stops_at_straight_down():
    from nbv_mj.geometry import steeper_approach

    T = _tilted_grasp(50.0).T_base_tcp
    for deg, expected_tilt in ((15.0, 35.0), (30.0, 20.0), (90.0, 0.0)):
        S = steeper_approach(T, deg)
        assert np.allclose(S[:3, 3], T[:3, 3]) and np.allclose(S[:3, 0], T[:3, 0])  # same fingertips
        assert np.isclose(np.degrees(np.arccos(-S[2, 2])), expected_tilt, atol=1e-6)
        assert np.allclose(S[:3, :3].T @ S[:3, :3], np.eye(3))


def test_an_unreachable_approach_is_replaced_by_a_steeper_one():
    grasp = _tilted_grasp(50.0)
    chosen = _selector(TiltLimitedIK(max_deg=25.0)).select([grasp], np.zeros(7))
    assert chosen is not None and np.isclose(np.degrees(np.arccos(-chosen.grasp.T_base_tcp[2, 2])), 20.0)
    assert np.allclose(chosen.grasp.T_base_tcp[:3, 3], grasp.T_base_tcp[:3, 3])
    # Off, the grasp has no plan.
    off = _selector(TiltLimitedIK(max_deg=25.0), SelectionConfig(steeper_approaches_deg=()))
    assert off.select([grasp], np.zeros(7)) is None


def test_steeper_approach_angles_outside_0_to_90_degrees_are_refused():
    import pytest

    from nbv_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="steeper_approaches_deg"):
        PolicyConfig().with_overrides(["selection.steeper_approaches_deg=15,120"])
    off = PolicyConfig().with_overrides(["selection.steeper_approaches_deg="])
    assert off.selection.steeper_approaches_deg == ()
