"""``make_scene``: a scene by name (packed, pile or a YAML file), the same for the same seed;
the committed hardware scenes settle with their target in view; bad names and files are clear
errors."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.experiments.runner import trial_seed
from nbv_mj.paths import asset_path
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.object_sets import shared_objects_root
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import visible_pixels
from nbv_mj.workspace import WORKSPACE

FAVOURABLE = str(asset_path("scenes", "generated", "a_favourable.yaml"))  # no VGN folder needed
# VGN's objects (the paper's sets) are read from the shared folder; CI has it, others may not.
_needs_vgn = pytest.mark.skipif(not (shared_objects_root() / "vgn" / "packed").is_dir(),
                                reason="needs VGN's object sets under $NBV_MJ_SHARED_OBJECTS/vgn")


def _json_bytes(scene, tmp_path, name):
    path = tmp_path / f"{name}.json"
    scene.save(path)
    return path.read_bytes()


@pytest.mark.parametrize("kind", ["packed", "pile", FAVOURABLE])
def test_same_seed_same_scene_json_and_other_seeds_differ(kind, tmp_path):
    first = _json_bytes(make_scene(kind, 3)[0], tmp_path, "a")
    again = _json_bytes(make_scene(kind, 3)[0], tmp_path, "b")
    other = _json_bytes(make_scene(kind, 4)[0], tmp_path, "c")
    assert first == again
    assert first != other


def test_yaml_scene_settles_on_the_table():
    scene, _ = make_scene(FAVOURABLE, 0)
    assert scene.kind == "yaml" and scene.target == "target_can"
    assert all(abs(o.position[2]) < 0.003 for o in scene.objects)  # fell the 2 mm, at rest


@pytest.mark.parametrize("kind, objects, match", [
    ("packed", "no_such_set", "unknown object set 'no_such_set'"),
    ("heap", None, "unknown scene 'heap'"),
    ("missing.yaml", None, "missing.yaml does not exist"),
])
def test_unknown_names_are_clear_errors(kind, objects, match):
    with pytest.raises(InputError, match=match):
        make_scene(kind, 0, objects)


def test_object_folder_without_meshes_is_an_error(tmp_path):
    (tmp_path / "notes.txt").write_text("no meshes here")
    with pytest.raises(InputError, match="no valid meshes"):
        make_scene("packed", 0, str(tmp_path))


@pytest.mark.parametrize("body, match", [
    # Two cans in the same place.
    (("  - {name: a, model: test_03_can, position: [0.5, 0.0, 0.002]}\n"
      "  - {name: b, model: test_03_can, position: [0.51, 0.0, 0.002]}\n"), "start inside"),
    # A can laid on its side with its origin (base centre) on the table: half sunk into it.
    ("  - {name: a, model: test_03_can, position: [0.5, 0.0, 0.0], rpy: [1.5708, 0, 0]}\n",
     "start inside"),
    # A bottle at the edge, tipped outwards: it falls off the workspace.
    ("  - {name: a, model: test_18_bottle, position: [0.645, 0.0, 0.03], rpy: [0, 0.6, 0]}\n",
     "left the workspace"),
    ("  - {name: a, model: train_00_box, position: [0.5, 0.0, 0.002]}\n", "not in the object set"),
])
def test_yaml_scenes_that_cannot_settle_name_the_objects(tmp_path, body, match):
    path = tmp_path / "bad.yaml"
    path.write_text("object_set: test\nobjects:\n" + body)
    with pytest.raises(InputError, match=match):
        make_scene(str(path), 0)


@pytest.mark.parametrize("name, visible_fraction, on_side", [
    pytest.param("a_favourable", (0.95, 1.0), None, marks=_needs_vgn),
    pytest.param("b_occluded", (0.0, 0.4), None, marks=_needs_vgn),
    pytest.param("c_occluded", (0.0, 0.7), None, marks=_needs_vgn),
    pytest.param("d_cup_on_side", (0.95, 1.0), "mug", marks=_needs_vgn),
    ("generated/a_favourable", (0.95, 1.0), None), ("generated/b_occluded", (0.0, 0.4), None),
    ("generated/c_occluded", (0.0, 0.7), None), ("generated/d_bowl_on_side", (0.95, 1.0), "bowl")])
def test_hardware_scenes_settle_with_the_target_in_view(name, visible_fraction, on_side):
    # seeds 0 and 1, and the first two trials of a run with --seed 1000 (the Table II seed),
    # whose randomized poses once pushed an object at the far edge out of the workspace
    for seed in (0, 1, trial_seed(1000, 0), trial_seed(1000, 1)):
        scene, models = make_scene(str(asset_path("scenes", f"{name}.yaml")), seed)
        sim = Simulation(scene, models)
        for o in scene.objects:
            lo, hi = sim.object_bbox(o.name)
            assert WORKSPACE.contains((lo + hi) / 2), (name, seed, o.name)
        alone = tuple(o for o in scene.objects if o.name == scene.target)
        target_only = replace(scene, objects=alone)
        shown = _pixels(sim)[scene.target]
        assert shown >= 100
        fraction = shown / _pixels(Simulation(target_only, models))[scene.target]
        assert visible_fraction[0] <= fraction <= visible_fraction[1], (name, seed, fraction)
        if on_side is not None:  # the vessel still lies on its side: its axis (z) is horizontal
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, sim.object_pose(on_side)[1])
            assert abs(R[8]) < np.sin(np.deg2rad(15))


def _pixels(sim):
    with DepthCamera(sim.model) as camera:
        return visible_pixels(sim, camera.render_segmentation(sim.data))
