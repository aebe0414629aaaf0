"""Object sets: the committed set, VGN's sets by name, folders, bad names and files, and the
fixed split by object (SET@fit / SET@heldout)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
import trimesh

from nbv_mj.errors import InputError
from nbv_mj.paths import asset_path
from nbv_mj.sim import object_generator as gen
from nbv_mj.sim.object_sets import (
    HELDOUT_FRACTION,
    is_heldout,
    load_object_set,
    parse_part,
    select_part,
    shared_objects_root,
)

VGN = shared_objects_root() / "vgn"
needs_vgn = pytest.mark.skipif(not (VGN / "packed" / "train").is_dir(),
                               reason="shared VGN object sets not present")


@dataclass
class Named:
    name: str


def test_the_split_depends_on_the_name_alone():
    names = [f"object_{i}" for i in range(2000)]
    held = [n for n in names if is_heldout(n)]
    assert abs(len(held) / len(names) - HELDOUT_FRACTION) < 0.02
    models = [Named(n) for n in names]
    fit, out = select_part(models, "fit", "x@fit"), select_part(models, "heldout", "x@heldout")
    assert {m.name for m in out} == set(held) and not {m.name for m in fit} & set(held)
    assert len(fit) + len(out) == len(names)
    # A subset of the set splits the same way: membership never depends on the neighbours.
    assert {m.name for m in select_part(models[::7], "heldout", "x")} == set(held) & set(names[::7])


def test_suffix_parsing_and_errors():
    assert parse_part("vgn:pile/train@heldout") == ("vgn:pile/train", "heldout")
    assert parse_part("train") == ("train", None)
    with pytest.raises(InputError, match="unknown part 'val'"):
        parse_part("train@val")
    fit_only = next(f"o{i}" for i in range(100) if not is_heldout(f"o{i}"))
    with pytest.raises(InputError, match="'one@heldout' is empty"):
        select_part([Named(fit_only)], "heldout", "one@heldout")


def test_named_sets_split_into_disjoint_parts():
    whole = load_object_set("train")
    fit, held = load_object_set("train@fit"), load_object_set("train@heldout")
    assert {m.name for m in fit} | {m.name for m in held} == {m.name for m in whole}
    assert not {m.name for m in fit} & {m.name for m in held} and held


@pytest.mark.skipif(not (shared_objects_root() / "vgn" / "pile" / "train").is_dir(),
                    reason="VGN's object sets are not at ../shared/objects/vgn")
def test_the_pile_holdout_is_the_one_the_model_card_names():
    held = [m.name for m in load_object_set("vgn:pile/train@heldout")]
    assert len(held) == 27 and "padlock" in held and "tomato_soup_can" in held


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


@needs_vgn
def test_vgn_sets_by_name():
    # the paper's Table II set, and the new names of the train sets (the old ones are aliases)
    test_set = load_object_set("vgn:packed/test")
    assert [o.name for o in test_set] == [o.name for o in load_object_set(str(VGN / "packed" / "test"))]
    assert len(test_set) == 16
    assert load_object_set("vgn:packed/train") == load_object_set("vgn-packed")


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


def test_folder_without_meshes(tmp_path, write_vgn_object):
    with pytest.raises(InputError, match="no valid meshes"):
        load_object_set(str(tmp_path))
    (tmp_path / "notes.txt").write_text("nothing here")
    (tmp_path / "train").mkdir()
    write_vgn_object(tmp_path / "train", "cube", trimesh.creation.box((0.04, 0.04, 0.04)))
    with pytest.raises(InputError, match=r"no valid meshes.*\['train'\]"):
        load_object_set(str(tmp_path))


def test_broken_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(InputError, match="unreadable"):
        load_object_set(str(tmp_path))
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"format": "nbv_mj-objects/1", "objects": [{"name": "a"}]}))
    with pytest.raises(InputError, match="entry 0"):
        load_object_set(str(tmp_path))
