"""The VGN-layout importer: URDFs, convex parts (CoACD only for concave ones) and its cache."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import trimesh

from nbv_mj.errors import InputError
from nbv_mj.sim import vgn_import
from nbv_mj.sim.object_sets import load_object_set, shared_objects_root

VGN = shared_objects_root() / "vgn"
needs_vgn = pytest.mark.skipif(not (VGN / "packed" / "train").is_dir(),
                               reason="shared VGN object sets not present")


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    # One cache per test session (and xdist worker), never the user's.
    monkeypatch.setenv(vgn_import.CACHE_ENV, str(tmp_path_factory.getbasetemp() / "obj-cache"))


@needs_vgn
def test_vgn_packed_loads_fast_and_compiles(drop_objects, assert_settled):
    objects = load_object_set("vgn-packed")
    assert len(objects) == 114
    assert all(o.category == "vgn" and o.mass > 0 for o in objects)
    assert load_object_set(str(VGN / "packed" / "train")) == objects
    _, data, start = drop_objects(objects[:5], seconds=1.0, scale=0.8, visual=True)
    assert_settled(data, start, upright=False)


@needs_vgn
def test_vgn_pile_multipart_objects(drop_objects):
    folder = VGN / "pile" / "train"
    multipart = [p for p in sorted(folder.glob("*.urdf"))
                 if (folder / f"{p.stem}_collision.obj").read_text().count("\no ") > 1][:2]
    objects = [vgn_import.load_vgn_object(p) for p in multipart]
    assert all(len(o.collision_meshes) > 1 for o in objects)
    _, data, _ = drop_objects(objects, seconds=1.0)
    assert np.isfinite(data.qpos).all() and np.abs(data.qvel).max() < 0.1


def test_importer_decomposes_concave_part_once(tmp_path, monkeypatch, drop_objects, assert_settled,
                                               write_vgn_object, l_shape):
    write_vgn_object(tmp_path, "ell", l_shape, mass=0.2)
    write_vgn_object(tmp_path, "cube", trimesh.creation.box((0.04, 0.04, 0.04)), mass=0.05,
                scale='scale="0.5 0.5 0.5"')
    objects = {o.name: o for o in load_object_set(str(tmp_path))}
    ell, cube = objects["ell"], objects["cube"]
    assert len(ell.collision_meshes) >= 2  # CoACD split the L
    assert len(cube.collision_meshes) == 1
    np.testing.assert_allclose(cube.bounds()[1] - cube.bounds()[0], 0.02, atol=1e-6)
    assert ell.mass == pytest.approx(0.2)

    def fail(*args, **kwargs):
        raise AssertionError("decomposed again instead of using the cache")

    monkeypatch.setattr(vgn_import, "decompose", fail)
    assert load_object_set(str(tmp_path)) == [cube, ell]
    _, data, start = drop_objects([cube, ell], scale=1.0)
    assert_settled(data, start)


def test_a_cache_entry_removed_by_another_process_is_built_again(tmp_path, monkeypatch, write_vgn_object):
    # Datagen runs started together build the same entries; one may see its fresh entry swapped
    # out by another before it reads it back. That is a rebuild, not an error.
    write_vgn_object(tmp_path, "cube", trimesh.creation.box((0.04, 0.04, 0.04)), mass=0.05)
    build, calls = vgn_import._build, []

    def build_then_lose_it(info, folder):
        build(info, folder)
        calls.append(folder)
        if len(calls) == 1:
            shutil.rmtree(folder)

    monkeypatch.setattr(vgn_import, "_build", build_then_lose_it)
    (cube,) = load_object_set(str(tmp_path))
    assert len(calls) == 2 and all(p.is_file() for p in cube.collision_meshes)

    monkeypatch.setattr(vgn_import, "_build", lambda info, folder: None)  # never lands
    monkeypatch.setenv(vgn_import.CACHE_ENV, str(tmp_path / "other-cache"))
    with pytest.raises(InputError, match="could not be written"):
        load_object_set(str(tmp_path))


@pytest.mark.parametrize("urdf, message", [
    ("<robot><link>", "unreadable"),
    ("<robot><link name='a'><collision><geometry><mesh filename='x_collision.obj'/>"
     "</geometry></collision></link></robot>", "mass"),
    ("<robot><link name='a'><inertial><mass value='0.1'/></inertial><collision><geometry>"
     "<box size='0.03 0.03 0.03'/></geometry></collision></link></robot>", "mesh"),
    ("<robot><link name='a'><inertial><mass value='-1'/></inertial></link></robot>", "mass"),
    ("<robot><link name='a'><inertial><mass value='0.1'/></inertial><collision><geometry>"
     "<mesh filename='missing.obj'/></geometry></collision></link></robot>", "does not exist"),
])
def test_malformed_urdf(tmp_path, urdf, message):
    (tmp_path / "x.urdf").write_text(urdf)
    with pytest.raises(InputError, match=message) as info:
        load_object_set(str(tmp_path))
    assert "x.urdf" in str(info.value)
