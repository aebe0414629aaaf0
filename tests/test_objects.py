"""Object models: adding them to an MjSpec, and how the committed set simulates."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.sim import object_generator as gen
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.objects import add_object


def test_add_object_geoms_mass_and_shared_assets():
    obj = next(o for o in load_object_set("train") if o.category == "mug")
    spec = mujoco.MjSpec()
    add_object(spec, obj, "a", visual=True, rgba=(1, 0, 0, 1))
    add_object(spec, obj, "b", pos=(0.2, 0, 0))
    add_object(spec, obj, "c", pos=(0.4, 0, 0), quat=(2, 0, 0, 0), scale=0.5)
    model = spec.compile()
    n = len(obj.collision_meshes)
    assert model.nmesh == 2 * n + 1  # a and b share meshes; c has its own scale; a's visual
    a = model.body("a").id
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == a]
    visual = model.geom("a_visual").id
    assert len(geoms) == n + 1
    assert model.geom_contype[visual] == 0 and model.geom_conaffinity[visual] == 0
    assert model.geom_group[visual] == 1
    assert all(model.geom_group[g] == 0 and model.geom_contype[g] == 1
               for g in geoms if g != visual)
    np.testing.assert_allclose(model.geom_rgba[visual], (1, 0, 0, 1))
    assert model.body_mass[a] == pytest.approx(obj.mass)
    assert model.body_mass[model.body("c").id] == pytest.approx(obj.mass / 8)
    lo, hi = obj.bounds(0.5)
    np.testing.assert_allclose((lo, hi), np.array([obj.aabb_min, obj.aabb_max]) * 0.5)


def test_add_object_rejects_bad_input():
    obj = load_object_set("test")[0]
    spec = mujoco.MjSpec()
    add_object(spec, obj, "x")
    with pytest.raises(InputError, match="already used"):
        add_object(spec, obj, "x")
    with pytest.raises(InputError, match="scale"):
        add_object(spec, obj, "y", scale=0.0)
    with pytest.raises(InputError, match="quat"):
        add_object(spec, obj, "y", quat=(0, 0, 0, 0))
    with pytest.raises(InputError, match="finite"):
        add_object(spec, obj, "y", pos=(0, np.nan, 0))


def test_committed_set_drops_stably(drop_objects, assert_settled):
    objects = load_object_set("train")
    one_each = [next(o for o in objects if o.category == c) for c in gen.CATEGORIES]
    model, data, start = drop_objects(one_each, visual=True)
    assert model.nbody == len(one_each) + 1
    assert_settled(data, start)


def test_scaled_objects_drop_stably(drop_objects, assert_settled):
    objects = load_object_set("test")[:6]
    _, data, start = drop_objects(objects, scale=0.8)
    assert_settled(data, start)
