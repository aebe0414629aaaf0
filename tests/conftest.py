"""Fixtures shared by several test files: an untrained VGN, a two-box scene, a stand-in IK."""

import numpy as np
import pytest
from sim_helpers import box_model, hand_scene, resting_box

from nbv_mj.geometry import make_pose
from nbv_mj.robot.ik import IKResult


class HeightLimitedIK:
    """A stand-in IK that reaches every pose below ``max_z`` and nothing above it."""

    def __init__(self, max_z: float) -> None:
        self.max_z = max_z
        self.solved: list[np.ndarray] = []

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        self.solved.append(T[:3, 3].copy())
        return IKResult(np.full(7, T[2, 3]), bool(T[2, 3] < self.max_z), 0.0, 0.0, 1)

    def forward(self, q: np.ndarray) -> np.ndarray:
        return make_pose(np.eye(3), [10.0, 10.0, 10.0])  # far outside every map: paths stay free


@pytest.fixture
def height_limited_ik() -> type[HeightLimitedIK]:
    """:class:`HeightLimitedIK`, to build with the height a test needs."""
    return HeightLimitedIK


@pytest.fixture(scope="session")
def untrained_vgn():
    """A seeded, untrained VGN on the CPU (one thread)."""
    import torch

    from nbv_mj.grasping.detection import VGN
    from nbv_mj.grasping.network import VGNNet

    torch.manual_seed(0)
    torch.set_num_threads(1)
    return VGN.from_network(VGNNet())


@pytest.fixture(scope="session")
def two_boxes(tmp_path_factory):
    """A tall box in front of a small target box, the target named: (scene, models)."""
    folder = tmp_path_factory.mktemp("boxes")
    big, small = box_model(folder, "big", (0.06, 0.12, 0.14)), box_model(folder, "small", (0.04, 0.05, 0.05))
    scene = hand_scene((resting_box("front", big, 0.47, 0.0), resting_box("target", small, 0.56, 0.02)))
    return scene.__class__(**{**scene.__dict__, "target": "target"}), {"big": big, "small": small}
