"""The next-best-view policy's candidate views and their information gain (the untrained network
only fills the policy's detector slot)."""

import numpy as np

from nbv_mj.geometry import Intrinsics, invert
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.policies.policy import NextBestViewPolicy
from nbv_mj.robot import panda


def test_nbv_keeps_only_reachable_views_rolling_those_it_must(untrained_vgn):
    ik = robot_only_ik()
    policy = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    policy.activate(np.array([0.46, -0.04, 0.0]), np.array([0.54, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    assert len(policy.candidates) == 16  # two of them only with the image rolled about the axis
    for T in policy.candidates:
        assert ik.solve(T @ invert(T_tcp_cam), panda.HOME).reachable
        assert np.isclose(np.linalg.norm(T[:3, 3] - policy.sphere.centre), policy.sphere.radius)
        to_centre = (policy.sphere.centre - T[:3, 3]) / policy.sphere.radius
        assert np.allclose(T[:3, 2], to_centre)  # still looking at the box centre
    far = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    far.activate(np.array([1.5, -0.04, 0.0]), np.array([1.6, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    assert len(far.candidates) == 0  # out of reach: the episode aborts with "no reachable view"


def test_nbv_gain_counts_the_hidden_voxels_of_the_box(untrained_vgn):
    """With every voxel observed behind a surface, each view reveals part of the box, never more."""
    ik = robot_only_ik()
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    policy = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    policy.activate(np.array([0.46, -0.04, 0.0]), np.array([0.54, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    tsdf = policy.map.tsdf
    tsdf.values_wp.numpy()[:] = -0.5  # every voxel observed behind a surface, none in front
    tsdf.weights_wp.numpy()[:] = 1.0
    policy.frame_intrinsics = Intrinsics()
    gains = policy._gains(policy.candidates)
    box_voxels = np.prod(np.round((np.array([0.08, 0.08, 0.12])) / policy.config.voxel_size))
    assert gains.min() > 0 and gains.max() <= box_voxels
