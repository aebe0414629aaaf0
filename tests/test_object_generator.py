"""The object generator: the committed set regenerates bit for bit, and every category is
closed and fits the hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.paths import asset_path
from nbv_mj.sim import object_generator as gen
from nbv_mj.sim.meshes import write_obj


def _manifest(split: str) -> dict:
    return json.loads((asset_path("objects", split) / "manifest.json").read_text())


def test_committed_objects_are_graspable():
    for split in gen.SPLITS:
        for entry in _manifest(split)["objects"]:
            ext = entry["extents"]
            assert min(ext[:2]) <= 0.075, entry["name"]  # fits the 8 cm Panda hand
            assert 0.04 <= ext[2] <= 0.2, entry["name"]
            lo, hi = np.array(entry["aabb_min"]), np.array(entry["aabb_max"])
            assert abs(lo[2]) < 1e-3 and hi[2] > 0.03  # stands on z = 0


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
