"""Scene generation on the project's own object set: determinism, the packed protocol, objects
that stay in the workspace, bounded attempts, bad input, and the ``nbv-mj scene`` command."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import InputError, NbvError
from nbv_mj.geometry import Box
from nbv_mj.paths import asset_path
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.object_sets import load_object_set, shared_objects_root
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.scenes.generate import SceneConfig, generate_packed, generate_pile, place_packed
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import visible_pixels
from nbv_mj.workspace import WORKSPACE

FAVOURABLE = str(asset_path("scenes", "generated", "a_favourable.yaml"))  # no VGN folder needed


@pytest.fixture(scope="module")
def models():
    return load_object_set("test")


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


@pytest.mark.parametrize("generate", [generate_packed, generate_pile])
def test_settled_objects_are_inside_the_workspace(models, generate):
    by_name = {m.name: m for m in models}
    for seed in range(3):
        scene = generate(models, seed, "test")
        assert 4 <= len(scene.objects) <= 5
        sim = Simulation(scene, by_name)
        for name in scene.object_names():
            lo, hi = sim.object_bbox(name)
            assert WORKSPACE.contains((lo + hi) / 2), (seed, name, lo, hi)
            assert lo[2] > -0.005  # on the table, not in it


def test_packed_objects_stand_upright_scaled_and_apart(models, hand_scene):
    by_name = {m.name: m for m in models}
    for seed in range(5):
        placed = place_packed(models, np.random.default_rng(seed))
        assert 4 <= len(placed) <= 5
        for o in placed:
            _, x, y, _ = o.quaternion
            assert abs(x) < 1e-12 and abs(y) < 1e-12  # upright: a pure yaw
            assert 0.8 <= o.scale <= 1.0
        sim = Simulation(hand_scene(placed), by_name)  # forward-computed at the placement
        objects = {g for name in sim.object_body_ids for g in sim.object_geoms(name).tolist()}
        touching = [c for c in sim.data.contact[: sim.data.ncon]
                    if c.geom1 in objects or c.geom2 in objects]
        assert touching == []  # no initial contact with anything, the table included
        # Settled, they still stand (packed scenes keep objects upright).
        scene = generate_packed(models, seed, "test")
        for o in scene.objects:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, np.asarray(o.quaternion))
            assert R[8] > np.cos(np.deg2rad(20)), (seed, o.name)


def test_yaml_scene_settles_on_the_table(models):
    scene, _ = make_scene(FAVOURABLE, 0)
    assert scene.kind == "yaml" and scene.target == "target_can"
    assert all(abs(o.position[2]) < 0.003 for o in scene.objects)  # fell the 2 mm, at rest


TINY = Box((0.45, -0.02, 0.0), (0.49, 0.02, 0.3))


@pytest.mark.parametrize("generate, config, workspace", [
    (generate_packed, SceneConfig(), TINY),
    (generate_pile, SceneConfig(), TINY),
    (generate_packed, SceneConfig(min_objects=30, max_objects=30), WORKSPACE),  # never fit
])
def test_impossible_scenes_fail_after_bounded_attempts(models, generate, config, workspace):
    with pytest.raises(NbvError, match="no object fits|could not generate"):
        generate(models, 0, "test", config, workspace)


@pytest.mark.parametrize("generate", [generate_packed, generate_pile])
def test_huge_objects_are_refused_at_once(tmp_path, generate, box_model):
    huge = box_model(tmp_path, "crate", (0.4, 0.35, 0.3))
    with pytest.raises(NbvError, match="no object fits"):
        generate([huge], 0, "huge")


def test_pile_of_objects_that_always_roll_away_fails(tmp_path):
    # Balls dropped into the pile box roll off the workspace once the box is lifted.
    ball = _ball_model(tmp_path)
    config = SceneConfig(max_attempts=2, settle_time=1.0)
    with pytest.raises(NbvError, match="2 attempts"):
        generate_pile([ball], 0, "balls", config, Box((0.5, -0.03, 0.0), (0.6, 0.07, 0.3)))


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


@pytest.mark.parametrize("kind", ["packed", "pile", FAVOURABLE])
def test_scene_command_writes_json_and_images(kind, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["scene", "--scene", kind, "--seed", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "scene.json").read_text())
    assert doc["seed"] == 1 and doc["target"] in [o["name"] for o in doc["objects"]]
    lo, hi = np.array(doc["bbox_min"]), np.array(doc["bbox_max"])
    assert np.all(hi > lo) and WORKSPACE.contains((lo + hi) / 2)
    assert len(doc["arm_q"]) == 7
    depth = np.array(Image.open(out / "depth.png"))
    seg = np.array(Image.open(out / "segmentation.png"))
    assert depth.dtype == np.uint16 and depth.shape == (480, 640)
    assert 300 < np.median(depth[depth > 0]) < 1000  # mm: the table 0.5-0.7 m away
    target_label = 1 + [o["name"] for o in doc["objects"]].index(doc["target"])
    assert np.count_nonzero(seg == target_label) >= 100
    assert set(np.unique(seg)) <= set(range(len(doc["objects"]) + 1))


def test_console_script_matches_in_process_scene(tmp_path):
    # A fresh process (the installed nbv-mj entry point) places the same objects at the same
    # poses as this one.
    script = Path(sys.executable).with_name("nbv-mj")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    subprocess.run([str(script), "scene", "--scene", "packed", "--seed", "2", "--out",
                    str(tmp_path / "cli")], check=True, env=env, capture_output=True, timeout=120)
    scene, _ = make_scene("packed", 2)
    written = json.loads((tmp_path / "cli" / "scene.json").read_text())
    assert written["objects"] == scene.to_json()["objects"]
    for name in ("depth.png", "segmentation.png"):
        assert (tmp_path / "cli" / name).stat().st_size > 0


def test_scene_command_reports_bad_input_without_a_traceback(tmp_path):
    result = CliRunner().invoke(app, ["scene", "--scene", "heap", "--out", str(tmp_path)])
    assert result.exit_code != 0
    assert "unknown scene 'heap'" in result.output
    assert "Traceback" not in result.output


# VGN's objects (the paper's sets) are read from the shared folder; CI has it, others may not.
_needs_vgn = pytest.mark.skipif(not (shared_objects_root() / "vgn" / "packed").is_dir(),
                                reason="needs VGN's object sets under $NBV_MJ_SHARED_OBJECTS/vgn")


@pytest.mark.parametrize("name, visible_fraction, on_side", [
    pytest.param("a_favourable", (0.95, 1.0), None, marks=_needs_vgn),
    pytest.param("b_occluded", (0.0, 0.4), None, marks=_needs_vgn),
    pytest.param("c_occluded", (0.0, 0.7), None, marks=_needs_vgn),
    pytest.param("d_cup_on_side", (0.95, 1.0), "mug", marks=_needs_vgn),
    ("generated/a_favourable", (0.95, 1.0), None), ("generated/b_occluded", (0.0, 0.4), None),
    ("generated/c_occluded", (0.0, 0.7), None), ("generated/d_bowl_on_side", (0.95, 1.0), "bowl")])
def test_hardware_scenes_settle_with_the_target_in_view(name, visible_fraction, on_side):
    for seed in (0, 1):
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


def _ball_model(folder):
    import trimesh

    from nbv_mj.sim.meshes import mass_summary, write_obj
    from nbv_mj.sim.objects import ObjectModel

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    path = folder / "ball_collision.obj"
    write_obj(path, mesh)
    p = mass_summary([mesh], 0.05)
    return ObjectModel("ball", None, (path,), 0.05, tuple(p["com"]), tuple(p["inertia"]),
                       tuple(p["aabb_min"]), tuple(p["aabb_max"]), float(p["radius_xy"]))


# ------------------------------------------------------------------- scales

def test_scene_params_are_the_keys_of_the_dataset_manifests():
    # The keys of every datagen manifest written so far (runs/data/*).
    keys = {"arm_perturbation", "clearance", "max_attempts", "max_objects", "min_objects",
            "pile_box_height", "pile_drop_height", "pile_spread", "placement_margin",
            "placement_tries", "scale_range", "settle_time"}
    assert set(SceneConfig().params()) == keys


@pytest.mark.parametrize("scale_range", [(2.0, 1.4), (0.0, 1.0), (1.0, float("inf"))])
def test_bad_scale_ranges_are_refused(scale_range):
    with pytest.raises(InputError, match="scale_range"):
        SceneConfig(scale_range=scale_range)


def test_objects_that_do_not_fit_at_their_smallest_scale_are_refused(tmp_path, box_model):
    crate = box_model(tmp_path, "crate", (0.12, 0.12, 0.05))
    generate_pile([crate], 0, "one", SceneConfig(min_objects=1, max_objects=1))  # fits at 0.8
    with pytest.raises(NbvError, match="no object fits.*at scale 3.0"):
        generate_pile([crate], 0, "one", SceneConfig(min_objects=1, max_objects=1,
                                                     scale_range=(3.0, 3.0)))
