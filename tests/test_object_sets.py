"""The fixed split of an object set by object (SET@fit / SET@heldout)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from nbv_mj.errors import InputError
from nbv_mj.sim.object_sets import (
    HELDOUT_FRACTION,
    is_heldout,
    load_object_set,
    parse_part,
    select_part,
    shared_objects_root,
)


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
