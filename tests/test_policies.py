"""Every policy runs a whole episode in a small scene, and the runner writes whole JSON lines.

The network is a seeded, untrained VGN with a low quality threshold: these tests check the
closed loop's mechanics (simulated clock, stage timings, outcomes), not grasp quality.
"""

import json

import numpy as np
import pytest
import torch

from nbv_mj.experiments.episode import run_episode
from nbv_mj.experiments.results import read_results
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.grasping.network import VGNNet
from nbv_mj.policies.config import POLICIES, PolicyConfig
from nbv_mj.policies.loop import OUTCOMES, stage_summary
from nbv_mj.sim.scenes import make_scene

FAST = PolicyConfig(quality_threshold=0.5, detection=DetectionConfig(threshold=0.5), max_updates=6, window=3,
                    policy_rate=8.0)


@pytest.mark.parametrize("policy", POLICIES)
def test_each_policy_runs_an_episode_end_to_end(policy, untrained_vgn, two_boxes):
    scene, models = two_boxes
    result = run_episode(scene, models, policy, FAST, untrained_vgn)
    assert result.outcome in OUTCOMES and result.target == "target"
    assert result.views >= 1 and result.updates >= 1
    assert (result.grasp_pose is None) == (result.outcome == "aborted")  # a grasp was tried unless aborted
    assert len(result.camera_path) == len(result.update_ms) == result.updates  # one entry per update
    assert 0.0 <= result.search_s <= result.total_s
    stages = stage_summary(result)
    assert "total" in stages and all(v["max"] >= v["median"] >= 0 for v in stages.values())
    if policy == "nbv":
        assert {"tsdf", "vgn", "select", "ig"} <= set(stages)
    if policy == "initial-view":
        assert result.views == 1 and result.search_s == 0.0
    if policy in ("top-view", "top-trajectory"):
        assert result.search_s > 1.0  # the camera had to travel to the top of the sphere
        final = np.array(result.camera_path[-1])
        assert np.linalg.norm(final[:2] - [0.56, 0.02]) < 0.02  # above the target's centre
    if policy == "top-view":
        assert result.views == 1
    if policy == "top-trajectory":
        assert result.views == result.updates > 1


def test_nbv_stops_within_the_update_budget(untrained_vgn, two_boxes):
    scene, models = two_boxes
    config = PolicyConfig(quality_threshold=0.99, max_updates=4, window=10, min_gain=0.0, policy_rate=8.0)
    result = run_episode(scene, models, "nbv", config, untrained_vgn)
    assert result.updates <= 4
    assert result.outcome == "aborted"  # nothing reaches 0.99 with an untrained network


def test_generated_scene_episode(untrained_vgn):
    scene, models = make_scene("packed", 1, "test")
    result = run_episode(scene, models, "initial-view", FAST, untrained_vgn)
    assert result.target in scene.object_names()
    assert result.outcome in OUTCOMES
    assert result.views == result.updates == 1 and result.search_s == 0.0  # one image, no motion
    assert (result.grasp_pose is None) == (result.outcome == "aborted")


def test_run_cli_writes_and_resumes(tmp_path):
    from typer.testing import CliRunner

    from nbv_mj.cli import app

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "untrained.pt", VGNNet())
    out = tmp_path / "r.jsonl"
    args = ["run", "--protocol", "unfiltered", "--policy", "initial-view", "--scene", "packed", "--objects", "test",
            "--trials", "2", "--seed", "3", "--workers", "1", "--out", str(out), "--checkpoint", str(ckpt),
            "--set", "quality_threshold=0.5", "--set", "detection.threshold=0.5"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    header, records = read_results(out)
    assert sorted(r["trial"] for r in records) == [0, 1]
    for r in records:
        for key in ("seed", "policy", "scene", "target", "outcome", "views", "search_s", "total_s", "update_ms"):
            assert key in r
    config = header["run"]["config"]  # the nested config, with the overrides
    assert config["detection"]["threshold"] == 0.5 and config["quality_threshold"] == 0.5
    args[args.index("--trials") + 1] = "3"
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    records = [json.loads(line) for line in out.read_text().splitlines() if '"trial"' in line]
    assert sorted(r["trial"] for r in records) == [0, 1, 2]  # resumed: nothing run twice
    bad = CliRunner().invoke(app, args[:-1] + ["window=eight"])
    assert bad.exit_code != 0 and "window" in bad.output
    unknown = CliRunner().invoke(app, ["run", "--policy", "best", "--out", str(tmp_path / "x.jsonl"),
                                       "--checkpoint", str(ckpt)])
    assert unknown.exit_code != 0 and "unknown policy" in unknown.output
    np.testing.assert_equal(out.exists(), True)


def test_nbv_keeps_only_reachable_views_rolling_those_it_must(untrained_vgn):
    from nbv_mj.policies.loop import robot_only_ik
    from nbv_mj.geometry import invert
    from nbv_mj.policies.policy import NextBestViewPolicy
    from nbv_mj.robot import panda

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
    from nbv_mj.policies.loop import robot_only_ik
    from nbv_mj.geometry import Intrinsics, invert
    from nbv_mj.policies.policy import NextBestViewPolicy
    from nbv_mj.robot import panda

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
