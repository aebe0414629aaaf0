"""The simulator's policy loop on the Franka driver: a dry-run episode against franky-sim."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nbv_mj.experiments.hardware_episode import run_hardware_episode
from nbv_mj.policies.loop import OUTCOMES
from nbv_mj.grasping.detection import VGN, DetectionConfig
from nbv_mj.grasping.network import VGNNet
from nbv_mj.hardware import CameraConfig, HardwareConfig, make_franka_robot
from nbv_mj.testing.hardware_peers import (
    FrankySim,
    SoftwareDepthCamera,
    franky_sim_unavailable,
    realsense_unavailable,
    time_limit,
)
from nbv_mj.paths import asset_path
from nbv_mj.policies.config import PolicyConfig

SKIP = franky_sim_unavailable() or realsense_unavailable()


@pytest.mark.skipif(SKIP is not None, reason=SKIP or "")
@pytest.mark.parametrize("policy", ["initial-view", "nbv"])
def test_dry_run_episode_runs_the_policy_on_the_driver(policy):
    torch.manual_seed(0)
    torch.set_num_threads(1)
    vgn = VGN.from_network(VGNNet())
    config = PolicyConfig(max_updates=3, window=2, policy_rate=10.0, quality_threshold=0.99,
                          detection=DetectionConfig(threshold=0.99))
    hw = HardwareConfig(host="127.0.0.1", calibration=asset_path("calibration", "example_hand_eye.yaml"),
                        allow_example_calibration=True, realtime=False, confirm_motion=False, arm="fr3",
                        dry_run=True, ig_downsample=2, camera=CameraConfig(width=64, height=48))
    camera = SoftwareDepthCamera(width=64, height=48)
    with time_limit(90), FrankySim().start() as sim, camera.feeding(depth_m=0.5):
        hw = HardwareConfig(**{**hw.__dict__, "host": sim.host})
        with make_franka_robot(hw, camera_device=camera.device) as robot:
            q0 = robot.joint_state().position
            result, stop = run_hardware_episode(robot, np.array([0.45, -0.05, 0.0]), np.array([0.55, 0.05, 0.1]),
                                                policy, config, vgn)
            assert not stop
            assert result.outcome in OUTCOMES and result.updates >= 1 and result.views >= 1
            # no grasp of an untrained network reaches 0.99: the search must end without one
            assert result.outcome == "aborted" and result.reason.startswith("no grasp on the target")
            assert result.grasp_pose is None and len(result.camera_path) == len(result.update_ms)
            assert result.views == 1 if policy == "initial-view" else result.updates <= config.max_updates
            assert result.total_s >= result.search_s >= 0.0
            assert result.update_ms and "total" in result.update_ms[0]
            np.testing.assert_allclose(robot.joint_state().position, q0, atol=5e-3)  # dry run: nothing moved
