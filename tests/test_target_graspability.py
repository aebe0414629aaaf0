"""The target-graspability bound: free-hand labels on the target alone, then the arm."""

import numpy as np
import pytest

from nbv_mj.experiments.target_graspability import graspability, ring_views


def test_the_ring_looks_at_the_centre_from_above_and_around():
    centre = np.array([0.5, 0.0, 0.05])
    views = ring_views(centre, count=4, distance=0.4, polar_deg=45.0)
    assert views.shape == (5, 4, 4)
    assert np.allclose(views[0][:3, 3], centre + [0.0, 0.0, 0.4])
    for T in views:  # each optical axis points at the centre, from 0.4 m
        assert np.isclose(np.linalg.norm(T[:3, 3] - centre), 0.4)
        assert np.allclose(T[:3, 2], (centre - T[:3, 3]) / 0.4, atol=1e-9)
    assert np.allclose(views[1:, 2, 3] - centre[2], 0.4 * np.cos(np.radians(45.0)))


@pytest.mark.slow
def test_a_small_box_is_graspable_and_a_wide_cube_is_not(tmp_path, box_model, resting_box, hand_scene):
    small = box_model(tmp_path, "small", (0.04, 0.05, 0.06))
    wide = box_model(tmp_path, "wide", (0.12, 0.12, 0.12))
    scene = hand_scene((resting_box("small", small, 0.45, -0.12), resting_box("wide", wide, 0.5, 0.12)))
    models = {"small": small, "wide": wide}
    graspable = graspability(scene, models, "small", seed=3, candidates=24, arm_tries=2)
    assert graspable["model"] == "small" and graspable["candidates"] == 24
    assert 0 < graspable["free_hand_target_lifts"] <= graspable["free_hand_successes"]
    assert graspable["arm_target_lifts"] == 1 and graspable["arm"][-1] == "succeeded"
    hopeless = graspability(scene, models, "wide", seed=3, candidates=24, arm_tries=2)
    assert hopeless["free_hand_target_lifts"] == 0 and hopeless["arm"] == []
