"""A fixed split of an object set by object, for validation on objects never trained on.

``SET@fit`` and ``SET@heldout`` name the two parts of any set ``load_object_set`` accepts
(e.g. ``vgn:pile/train@heldout``). An object belongs to the held-out part when the first
bytes of the SHA-1 of its name fall below ``HELDOUT_FRACTION``: the split depends on the name
alone, so it is the same on every machine, for every subset of the set and in every run, and
an object added to a folder never moves another one.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Literal, TypeVar

from nbv_mj.errors import InputError

HELDOUT_FRACTION = 0.1
PARTS = ("fit", "heldout")
Part = Literal["fit", "heldout"]
SEPARATOR = "@"

_Named = TypeVar("_Named")


def is_heldout(name: str) -> bool:
    """Whether the object called ``name`` is in the held-out part of its set."""
    digest = hashlib.sha1(name.encode()).digest()
    return int.from_bytes(digest[:4], "big") / 2**32 < HELDOUT_FRACTION


def parse_part(key: str) -> tuple[str, Part | None]:
    """``("SET", part)`` for ``"SET@part"``, ``(key, None)`` without a suffix."""
    base, sep, part = key.rpartition(SEPARATOR)
    if not sep:
        return key, None
    if part not in PARTS:
        raise InputError(f"object set {key!r}: unknown part {part!r} after '{SEPARATOR}'; use "
                         f"{base}{SEPARATOR}fit or {base}{SEPARATOR}heldout")
    return base, part  # type: ignore[return-value]


def select_part(models: Sequence[_Named], part: Part, key: str) -> list[_Named]:
    """The objects of ``models`` (anything with a ``name``) in ``part``; never empty."""
    chosen = [m for m in models if is_heldout(m.name) == (part == "heldout")]  # type: ignore[attr-defined]
    if not chosen:
        raise InputError(f"object set {key!r} is empty: none of its {len(models)} objects falls in "
                         f"the {part} part; use the whole set")
    return chosen
