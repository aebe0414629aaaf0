"""The reference protocol: the authors' scene filter, their scenes, and its bad input."""

from pathlib import Path

import numpy as np
import pytest
import torch

from nbv_mj.errors import ConfigError
from nbv_mj.experiments.protocol import (
    REFERENCE_CAMERA,
    AcceptanceCounter,
    SceneDrawError,
    ValidityCheck,
    check_protocol,
    draw_reference_scene,
    policy_config,
    reference_world,
    scene_is_valid,
)
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.network import VGNNet
from nbv_mj.sim.scenes.generate import ReferenceSceneConfig, generate_reference
from nbv_mj.workspace import WORKSPACE

REFERENCE_ARM = ReferenceSceneConfig().arm_home


@pytest.fixture(scope="module")
def vgn():
    return VGN()  # the shipped weights: the check uses the run's detector


@pytest.fixture
def world(tmp_path: Path, box_model, resting_box, hand_scene):
    """``world(target_size, neighbour_size=None)``: the reference world of a box target (and a
    box beside it)."""
    def build(target_size, neighbour_size=None):
        target = box_model(tmp_path, "target_box", target_size)
        models, objects = {"target_box": target}, [resting_box("target", target, 0.5, 0.0)]
        if neighbour_size is not None:
            neighbour = box_model(tmp_path, "neighbour_box", neighbour_size)
            models["neighbour_box"] = neighbour
            objects.append(resting_box("neighbour", neighbour, 0.5, 0.1))
        return reference_world(hand_scene(tuple(objects), arm_q=REFERENCE_ARM), models)

    return build


def test_validity_accepts_a_graspable_target(world, vgn):
    assert scene_is_valid(world((0.05, 0.05, 0.08)), "target", vgn)


def test_validity_rejects_a_target_without_a_confident_grasp(world, vgn):
    # a 20 cm wide, 1 cm flat plate: wider than the hand, too thin to pinch; the graspable box
    # beside it has grasps, but none on the target
    sim = world((0.2, 0.08, 0.01), neighbour_size=(0.05, 0.05, 0.08))
    assert not scene_is_valid(sim, "target", vgn)
    assert scene_is_valid(sim, "neighbour", vgn)


def test_validity_views_circle_the_workspace_floor_centre():
    views = ValidityCheck().views()
    centre = np.array([0.5, 0.0, 0.0])
    assert views.shape == (4, 4, 4)
    np.testing.assert_allclose(np.linalg.norm(views[:, :3, 3] - centre, axis=1), 0.6)
    np.testing.assert_allclose(views[:, 2, 3], 0.6 * np.cos(np.pi / 4))
    for T in views:  # each looks at the centre
        to_centre = (centre - T[:3, 3]) / 0.6
        np.testing.assert_allclose(T[:3, 2], to_centre, atol=1e-9)


def test_reference_scene_generation(tmp_path, box_model):
    models = [box_model(tmp_path, f"box_{i}", (0.04, 0.04, 0.06 + 0.01 * i)) for i in range(3)]
    scene = generate_reference(models, seed=5)
    assert scene == generate_reference(models, seed=5)
    assert 1 <= len(scene.objects) <= 4
    lo, hi = WORKSPACE.lower[0] + 0.2 * 0.3, WORKSPACE.lower[0] + 0.8 * 0.3
    for o in scene.objects:
        assert lo <= o.position[0] <= hi and 0.8 <= o.scale <= 1.0
        assert o.quaternion[1] == 0.0 and o.quaternion[2] == 0.0  # upright: yaw only
    assert np.all(np.abs(np.subtract(scene.arm_q, REFERENCE_ARM)) <= 0.08 + 1e-12)


def test_the_same_seed_draws_the_same_accepted_scene_for_every_policy(vgn):
    # The draws depend on the trial seed, the object set and the detector only: two runs of
    # different policies call this with the same arguments and get the same scene.
    a = draw_reference_scene(1234, "test", vgn, AcceptanceCounter())
    b = draw_reference_scene(1234, "test", vgn, AcceptanceCounter())
    assert a[0].to_json() == b[0].to_json() and a[2] == b[2]
    assert a[0].target in a[0].object_names()


def test_a_detector_that_accepts_nothing_is_a_one_line_error(tmp_path):
    torch.manual_seed(0)
    untrained = VGN(save_checkpoint(tmp_path / "untrained.pt", VGNNet()))
    counter = AcceptanceCounter()
    with pytest.raises(SceneDrawError, match=r"no valid scene .* in 2 draws \(acceptance so far 0/2 = 0.0 %\)"):
        draw_reference_scene(7, "test", untrained, counter, max_draws=2)


def test_protocol_names_and_settings():
    assert check_protocol("reference") == "reference"
    with pytest.raises(ConfigError, match="unknown protocol 'paper'.*reference.*unfiltered"):
        check_protocol("paper")
    ref = policy_config("reference", ["window=8"])
    d = ref.detection
    assert (d.threshold, d.nms_window, d.min_width, d.max_width, ref.stopping, ref.window) == \
        (0.9, 3, 0.0, None, "reference", 8)
    assert ref.selection.grasp_on_target == "tcp" and d == ValidityCheck().detection
    assert ref.ig_band == 0.98 and policy_config("unfiltered").ig_band is None  # the IG's grid reading
    assert policy_config("unfiltered") == policy_config("unfiltered", [])
    intr = REFERENCE_CAMERA.intrinsics
    assert (intr.width, intr.height, intr.near, intr.far) == (320, 240, 0.01, 1.0)
    assert 2 * np.arctan(intr.height / 2 / intr.fy) == pytest.approx(0.96)


@pytest.mark.slow  # two runs with spawned workers: ~20 s
def test_two_policies_run_on_the_same_accepted_scenes(tmp_path):
    # Through the runner (spawned workers, each with its own detector and counter): the same seed
    # under reference gives both policies the same drawn scenes, targets and draw counts.
    from nbv_mj.experiments.report import summarize
    from nbv_mj.experiments.results import read_results
    from nbv_mj.experiments.runner import RunSpec, run_trials

    config = policy_config("reference", ["max_updates=2", "window=1", "policy_rate=8.0"]).to_dict()
    runs = {}
    for policy in ("initial-view", "top-view"):
        out = tmp_path / f"{policy}.jsonl"
        run_trials(RunSpec(policy, "packed", "test", 31, None, config, "reference"), 1, out)
        runs[policy] = sorted((r["trial"], r["seed"], r["draws"], r["target"]) for r in read_results(out)[1])
    assert runs["initial-view"] == runs["top-view"] and len(runs["top-view"]) == 1
    summary = summarize(read_results(tmp_path / "top-view.jsonl")[1])["top-view"]
    draws = sum(d for _, _, d, _ in runs["top-view"])
    assert summary["filtered"] and summary["acceptance_rate"] == pytest.approx(1 / draws)
