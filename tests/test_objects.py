"""Objects: the committed generated set, the generator, the VGN importer and add_object."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from nbv_mj.errors import InputError
from nbv_mj.paths import asset_path
from nbv_mj.sim import object_generator as gen
from nbv_mj.sim import vgn_import
from nbv_mj.sim.meshes import mass_summary, write_obj
from nbv_mj.sim.object_sets import load_object_set, shared_objects_root
from nbv_mj.sim.objects import ObjectModel, add_object

VGN = shared_objects_root() / "vgn"
needs_vgn = pytest.mark.skipif(not (VGN / "packed" / "train").is_dir(),
                               reason="shared VGN object sets not present")


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    # One cache per test session (and xdist worker), never the user's.
    monkeypatch.setenv(vgn_import.CACHE_ENV, str(tmp_path_factory.getbasetemp() / "obj-cache"))


def _manifest(split: str) -> dict:
    return json.loads((asset_path("objects", split) / "manifest.json").read_text())


def _drop(objects: list[ObjectModel], seconds: float = 1.5, scale: float = 1.0,
          visual: bool = False) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    """Place objects upright 5 mm above a plane, 15 cm apart; simulate; return start pos."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    for k, obj in enumerate(objects):
        lo, _ = obj.bounds(scale)
        add_object(spec, obj, f"obj{k}", pos=[0.15 * k, 0, 0.005 - lo[2]], scale=scale,
                   visual=visual)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.xpos[1:].copy()
    mujoco.mj_step(model, data, int(seconds / model.opt.timestep))
    return model, data, start


def _assert_settled(data: mujoco.MjData, start: np.ndarray, upright: bool = True) -> None:
    assert np.isfinite(data.qpos).all()
    assert np.abs(data.qvel).max() < 0.05, "objects still move after settling"
    drift = np.linalg.norm(data.xpos[1:, :2] - start[:, :2], axis=1)
    assert drift.max() < 0.02, f"objects slid {drift.max():.3f} m"
    assert (data.xpos[1:, 2] > start[:, 2] - 0.02).all(), "objects sank or fell"
    if upright:
        body_z = data.xmat[1:].reshape(-1, 3, 3)[:, :, 2]
        assert (body_z[:, 2] > 0.99).all(), "upright objects tipped over"


# --- committed generated set ------------------------------------------------------------------


def test_committed_set_loads_and_is_small():
    train, test = load_object_set("train"), load_object_set("test")
    assert load_object_set() == train
    assert len(train) == 40 and len(test) == 20
    names = [o.name for o in train + test]
    assert len(set(names)) == len(names)
    assert {o.category for o in train} == set(gen.CATEGORIES)
    for obj in train + test:
        assert 1 <= len(obj.collision_meshes) <= gen.MAX_PARTS
        assert gen.MASS_RANGE[0] <= obj.mass <= gen.MASS_RANGE[1]
        assert obj.visual_mesh.is_file() and all(p.is_file() for p in obj.collision_meshes)
    size = sum(p.stat().st_size for p in asset_path("objects").rglob("*") if p.is_file())
    assert size < 5e6, f"committed object set is {size / 1e6:.1f} MB"


def test_committed_objects_are_graspable():
    for split in gen.SPLITS:
        for entry in _manifest(split)["objects"]:
            ext = entry["extents"]
            assert min(ext[:2]) <= 0.075, entry["name"]  # fits the 8 cm Panda hand
            assert 0.04 <= ext[2] <= 0.2, entry["name"]
            lo, hi = np.array(entry["aabb_min"]), np.array(entry["aabb_max"])
            assert abs(lo[2]) < 1e-3 and hi[2] > 0.03  # stands on z = 0


def test_manifest_mass_properties_match_files():
    for obj in load_object_set("test"):
        parts = [trimesh.load(p, force="mesh", process=False) for p in obj.collision_meshes]
        ref = mass_summary(parts, obj.mass)
        np.testing.assert_allclose(obj.com, ref["com"], atol=1e-6)
        np.testing.assert_allclose(obj.inertia, ref["inertia"], rtol=1e-4, atol=1e-10)
        np.testing.assert_allclose(obj.bounds()[0], ref["aabb_min"], atol=1e-6)
        np.testing.assert_allclose(obj.bounds()[1], ref["aabb_max"], atol=1e-6)


def test_committed_set_drops_stably():
    objects = load_object_set("train")
    one_each = [next(o for o in objects if o.category == c) for c in gen.CATEGORIES]
    model, data, start = _drop(one_each, visual=True)
    assert model.nbody == len(one_each) + 1
    _assert_settled(data, start)


def test_scaled_objects_drop_stably():
    objects = load_object_set("test")[:6]
    _, data, start = _drop(objects, scale=0.8)
    _assert_settled(data, start)


# --- generator ---------------------------------------------------------------------------------


def test_visual_meshes_regenerate_bit_for_bit(tmp_path):
    for split in gen.SPLITS:
        manifest = _manifest(split)
        for i, entry in enumerate(manifest["objects"]):
            obj = gen.generate_object(manifest["seed"], split, i, decompose_parts=False)
            assert obj.name == entry["name"]
            write_obj(tmp_path / "v.obj", obj.visual)
            committed = asset_path("objects", split, entry["visual"]).read_bytes()
            assert (tmp_path / "v.obj").read_bytes() == committed, entry["name"]


def test_regenerated_object_is_identical(tmp_path):
    # A box: the full path (parts, manifest entry) without spending time in CoACD.
    entry = _manifest("train")["objects"][0]
    assert entry["category"] == "box"
    regenerated = gen.write_object(gen.generate_object(0, "train", 0), tmp_path)
    assert regenerated == entry
    for name in [entry["visual"], *entry["collision"]]:
        assert (tmp_path / name).read_bytes() == asset_path("objects", "train", name).read_bytes()


def test_every_category_is_closed_and_graspable():
    for i in range(len(gen.CATEGORIES)):
        obj = gen.generate_object(seed=123, split="test", index=i, decompose_parts=False)
        assert obj.visual.is_watertight and obj.visual.volume > 0, obj.name
        assert min(obj.visual.extents[:2]) <= 0.075, obj.name
        assert gen.MASS_RANGE[0] <= obj.mass <= gen.MASS_RANGE[1]


def test_generator_rejects_bad_arguments(tmp_path):
    with pytest.raises(InputError, match="split"):
        gen.generate_object(0, "validation", 0)
    with pytest.raises(InputError, match="counts"):
        gen.generate_object_set(tmp_path, n_train=-1, n_test=0)


# --- add_object --------------------------------------------------------------------------------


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


# --- VGN importer ------------------------------------------------------------------------------


URDF = """<?xml version="1.0"?>
<robot name="{name}"><link name="base_link">
  <inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
  </inertial>
  <visual><geometry><mesh filename="{name}_visual.obj"/></geometry></visual>
  <collision><geometry><mesh filename="{name}_collision.obj" {scale}/></geometry></collision>
</link></robot>
"""


def _vgn_object(folder: Path, name: str, mesh: trimesh.Trimesh, mass: float = 0.1,
                scale: str = "") -> Path:
    write_obj(folder / f"{name}_visual.obj", mesh)
    write_obj(folder / f"{name}_collision.obj", mesh)
    path = folder / f"{name}.urdf"
    path.write_text(URDF.format(name=name, mass=mass, scale=scale))
    return path


def _l_shape() -> trimesh.Trimesh:
    """A concave L-shaped prism (one closed component), 6 x 6 x 3 cm."""
    outline = np.array([[0, 0], [0.06, 0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.06], [0, 0.06]])
    n = len(outline)
    verts = np.vstack([np.c_[outline, np.zeros(n)], np.c_[outline, np.full(n, 0.03)]])
    faces = [[0, 2, 1], [0, 3, 2], [0, 5, 3], [3, 5, 4]]  # bottom, split at the inner corner
    faces += [[n + a, n + c, n + b] for a, b, c in faces]
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    mesh = trimesh.Trimesh(verts, faces, process=True)
    mesh.fix_normals()
    return mesh


@needs_vgn
def test_vgn_packed_loads_fast_and_compiles():
    objects = load_object_set("vgn-packed")
    assert len(objects) == 114
    assert all(o.category == "vgn" and o.mass > 0 for o in objects)
    assert load_object_set(str(VGN / "packed" / "train")) == objects
    _, data, start = _drop(objects[:5], seconds=1.0, scale=0.8, visual=True)
    _assert_settled(data, start, upright=False)


@needs_vgn
def test_vgn_sets_by_name():
    # the paper's Table II set, and the new names of the train sets (the old ones are aliases)
    test_set = load_object_set("vgn:packed/test")
    assert [o.name for o in test_set] == [o.name for o in load_object_set(str(VGN / "packed" / "test"))]
    assert len(test_set) == 16
    assert load_object_set("vgn:packed/train") == load_object_set("vgn-packed")


@needs_vgn
def test_vgn_pile_multipart_objects():
    folder = VGN / "pile" / "train"
    multipart = [p for p in sorted(folder.glob("*.urdf"))
                 if (folder / f"{p.stem}_collision.obj").read_text().count("\no ") > 1][:2]
    objects = [vgn_import.load_vgn_object(p) for p in multipart]
    assert all(len(o.collision_meshes) > 1 for o in objects)
    _, data, _ = _drop(objects, seconds=1.0)
    assert np.isfinite(data.qpos).all() and np.abs(data.qvel).max() < 0.1


def test_importer_decomposes_concave_part_once(tmp_path, monkeypatch):
    _vgn_object(tmp_path, "ell", _l_shape(), mass=0.2)
    _vgn_object(tmp_path, "cube", trimesh.creation.box((0.04, 0.04, 0.04)), mass=0.05,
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
    _, data, start = _drop([cube, ell], scale=1.0)
    _assert_settled(data, start)


# --- bad input ---------------------------------------------------------------------------------


def test_unknown_set_name_lists_valid_names():
    with pytest.raises(InputError, match="unknown object set 'kitchen'.*train.*vgn-packed"):
        load_object_set("kitchen")


def test_unknown_vgn_set_name_lists_the_vgn_sets():
    with pytest.raises(InputError, match="unknown object set 'vgn:packed/val'.*vgn:packed/test"):
        load_object_set("vgn:packed/val")


def test_missing_shared_set_names_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv("NBV_MJ_SHARED_OBJECTS", str(tmp_path))
    with pytest.raises(InputError, match="NBV_MJ_SHARED_OBJECTS"):
        load_object_set("vgn-pile")


def test_folder_without_meshes(tmp_path):
    with pytest.raises(InputError, match="no valid meshes"):
        load_object_set(str(tmp_path))
    (tmp_path / "notes.txt").write_text("nothing here")
    (tmp_path / "train").mkdir()
    _vgn_object(tmp_path / "train", "cube", trimesh.creation.box((0.04, 0.04, 0.04)))
    with pytest.raises(InputError, match=r"no valid meshes.*\['train'\]"):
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


def test_broken_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(InputError, match="unreadable"):
        load_object_set(str(tmp_path))
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"format": "nbv_mj-objects/1", "objects": [{"name": "a"}]}))
    with pytest.raises(InputError, match="entry 0"):
        load_object_set(str(tmp_path))
