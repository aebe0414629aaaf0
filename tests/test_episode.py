"""One simulated trial (``run_episode``): every policy runs a whole episode in a small scene, and
an episode whose camera cannot move ends with its reason.

The network is a seeded, untrained VGN with a low quality threshold: these tests check the
closed loop's mechanics (simulated clock, stage timings, outcomes), not grasp quality.
"""

import numpy as np
import pytest

from nbv_mj.experiments.episode import run_episode
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.policies.config import POLICIES, PolicyConfig
from nbv_mj.policies.loop import OUTCOMES, stage_summary
from nbv_mj.robot import diff_ik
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


def test_an_episode_whose_controller_is_infeasible_ends_with_a_reason(two_boxes, untrained_vgn, monkeypatch,
                                                                      no_qp):
    monkeypatch.setattr(diff_ik, "mink", no_qp)
    scene, models = two_boxes
    result = run_episode(scene, models, "top-view", FAST, untrained_vgn)
    assert result.outcome == "aborted" and result.reason == "top view unreachable"
    assert 1.0 <= result.search_s < 2.0  # dropped after the stall time, not at the 60 s limit


def test_a_search_past_its_time_limit_concludes_with_that_reason(untrained_vgn, two_boxes):
    scene, models = two_boxes
    config = PolicyConfig(quality_threshold=0.99, max_updates=50, window=10, min_gain=0.0, policy_rate=8.0,
                          max_search_time=0.2)  # s: the second update is past it
    result = run_episode(scene, models, "nbv", config, untrained_vgn)
    assert result.outcome == "aborted" and "search time limit" in result.reason
    assert 2 <= result.updates < 50
