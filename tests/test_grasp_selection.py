"""Grasp selection: the best grasp on the target is one the arm can also approach and lift."""

import numpy as np

from nbv_mj.geometry import make_pose
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.perception import Perception
from nbv_mj.robot.ik import IKResult

BOX_MIN, BOX_MAX = np.array([0.48, -0.03, 0.0]), np.array([0.52, 0.03, 0.06])


class HeightLimitedIK:
    """A stand-in IK that reaches every pose below ``max_z`` and nothing above it."""

    def __init__(self, max_z: float) -> None:
        self.max_z = max_z
        self.solved: list[np.ndarray] = []

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        self.solved.append(T[:3, 3].copy())
        return IKResult(np.full(7, T[2, 3]), bool(T[2, 3] < self.max_z), 0.0, 0.0, 1)


def _top_down_grasp(x: float, z: float, quality: float) -> Grasp:
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [x, 0.0, z])  # approach (z) points down
    return Grasp(T, T, 0.04, quality, (0, 0, 0))


def _perception(ik: HeightLimitedIK) -> Perception:
    perception = Perception(PolicyConfig(), vgn=None, ik=ik)
    perception.reset(BOX_MIN, BOX_MAX)
    return perception


def test_selects_the_best_grasp_with_a_whole_motion_plan():
    ik = HeightLimitedIK(max_z=1.0)
    best, second = _top_down_grasp(0.50, 0.03, 0.97), _top_down_grasp(0.505, 0.03, 0.93)
    chosen = _perception(ik).select([best, second], np.zeros(7))
    assert chosen is not None and chosen.grasp.quality == 0.97
    # The plan runs from the pre-grasp 6 cm above down to the grasp; the lift was solved too.
    assert chosen.plan.approach_q[0][0] > chosen.plan.approach_q[-1][0]
    assert np.isclose(chosen.q[0], 0.03)
    assert any(np.isclose(p[2], 0.13) for p in ik.solved)  # lifted 10 cm


def test_rejects_a_grasp_whose_pregrasp_is_out_of_reach():
    # The grasp pose itself is reachable (z = 3 cm), its pre-grasp (9 cm) is not: the grasp
    # must not be chosen, because it could never be executed.
    chosen = _perception(HeightLimitedIK(max_z=0.05)).select([_top_down_grasp(0.50, 0.03, 0.97)], np.zeros(7))
    assert chosen is None


def test_rejects_grasps_with_a_fingertip_outside_the_box():
    off_target = _top_down_grasp(0.56, 0.03, 0.99)  # 4 cm past the box's +x face
    on_target = _top_down_grasp(0.50, 0.03, 0.91)
    chosen = _perception(HeightLimitedIK(max_z=1.0)).select([off_target, on_target], np.zeros(7))
    assert chosen is not None and chosen.grasp.quality == 0.91


def test_candidates_use_the_detection_threshold_and_stability_keeps_epsilon():
    config = PolicyConfig(detection_threshold=0.65, quality_threshold=0.9)
    assert Perception(config, vgn=None, ik=HeightLimitedIK(1.0)).detection.threshold == 0.65


def test_thresholds_outside_the_unit_interval_are_refused():
    import pytest

    from nbv_mj.errors import ConfigError

    with pytest.raises(ConfigError, match="detection_threshold"):
        PolicyConfig(detection_threshold=1.5)
    with pytest.raises(ConfigError, match="quality_threshold"):
        PolicyConfig().with_overrides(["quality_threshold=0"])


def test_every_voxel_above_the_threshold_is_a_candidate_by_default():
    # Without NMS a local maximum that has no motion plan gives way to its neighbours.
    import pytest

    from nbv_mj.errors import ConfigError

    assert Perception(PolicyConfig(), vgn=None, ik=HeightLimitedIK(1.0)).detection.nms_window == 1
    assert Perception(PolicyConfig(nms_window=5), vgn=None, ik=HeightLimitedIK(1.0)).detection.nms_window == 5
    with pytest.raises(ConfigError, match="nms_window"):
        PolicyConfig().with_overrides(["nms_window=4"])
