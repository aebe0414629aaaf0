"""Mesh processing: mass properties, convexity and byte-stable OBJ files."""

from __future__ import annotations

import numpy as np
import trimesh

from nbv_mj.sim.meshes import is_convex_enough, mass_summary, round_mesh, write_obj
from nbv_mj.sim.object_sets import load_object_set


def test_manifest_mass_properties_match_files():
    for obj in load_object_set("test"):
        parts = [trimesh.load(p, force="mesh", process=False) for p in obj.collision_meshes]
        ref = mass_summary(parts, obj.mass)
        np.testing.assert_allclose(obj.com, ref["com"], atol=1e-6)
        np.testing.assert_allclose(obj.inertia, ref["inertia"], rtol=1e-4, atol=1e-10)
        np.testing.assert_allclose(obj.bounds()[0], ref["aabb_min"], atol=1e-6)
        np.testing.assert_allclose(obj.bounds()[1], ref["aabb_max"], atol=1e-6)


def test_convexity_of_a_box_and_an_l_shape(l_shape):
    assert is_convex_enough(trimesh.creation.box((0.04, 0.04, 0.04)))
    assert not is_convex_enough(l_shape)


def test_obj_files_are_byte_stable_and_match_the_rounded_mesh(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.0312345678)
    write_obj(tmp_path / "a.obj", mesh)
    write_obj(tmp_path / "b.obj", mesh.copy())
    assert (tmp_path / "a.obj").read_bytes() == (tmp_path / "b.obj").read_bytes()
    read = trimesh.load(tmp_path / "a.obj", force="mesh", process=False)
    np.testing.assert_array_equal(np.asarray(read.vertices), np.asarray(round_mesh(mesh).vertices))
