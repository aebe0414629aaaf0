"""The packed and pile generators on the project's own object set: the packed protocol, objects
that stay in the workspace, bounded attempts, scales and bad input."""


import mujoco
import numpy as np
import pytest

from nbv_mj.errors import InputError, NbvError
from nbv_mj.geometry import Box
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.scenes.generate import SceneConfig, generate_packed, generate_pile, place_packed
from nbv_mj.sim.simulation import Simulation
from nbv_mj.workspace import WORKSPACE


@pytest.fixture(scope="module")
def models():
    return load_object_set("test")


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
