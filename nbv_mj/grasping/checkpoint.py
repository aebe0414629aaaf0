"""Save and load VGN checkpoints with format, version and architecture checks.

A checkpoint is a ``torch.save``-d dict::

    {"format": "nbv_mj-vgn-checkpoint", "version": 2,
     "architecture": architecture(input mapping) (nbv_mj.grasping.network),
     "conventions": Conventions.record() (nbv_mj.grasping.conventions),
     "state_dict": {...}, "metadata": {...}}   # metadata: JSON-like training record

Version 1 files (the third shipped weights among them) carry no conventions record
and read as the project's own (:data:`~nbv_mj.grasping.conventions.OURS`).

Loading uses ``weights_only=True`` (no arbitrary code from pickles) and ``map_location``, so
a file written on CUDA loads on CPU and vice versa.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping.conventions import Conventions, conventions_for
from nbv_mj.grasping.network import ARCHITECTURE, INPUT_MAPPINGS, VGNNet, architecture, resolve_device
from nbv_mj.paths import asset_path

FORMAT = "nbv_mj-vgn-checkpoint"
VERSION = 2
_READS = (1, 2)  # version 1: no conventions record (ours)


SHIPPED = "shipped"  # names the shipped weights where a checkpoint path is asked for


def default_checkpoint_path() -> Path:
    """The shipped weights, ``assets/weights/vgn.pt``."""
    return asset_path("weights", "vgn.pt")


def checkpoint_file(checkpoint: str) -> Path:
    """The weights file that ``checkpoint`` (a path, or ``"shipped"``) names; it must exist."""
    path = default_checkpoint_path() if checkpoint == SHIPPED else Path(checkpoint)
    if not path.is_file():
        raise InputError(f"VGN checkpoint {checkpoint!r} is not a file; pass a checkpoint (.pt) "
                         f"or {SHIPPED!r}")
    return path


def checkpoint_option(checkpoint: str | None) -> str | None:
    """A command's ``--checkpoint``, checked before the command starts: ``None`` names the
    shipped weights, and so does ``"shipped"`` (both record the same run); any other value must
    be a file (:func:`checkpoint_file`) and is returned as given."""
    if checkpoint is None or checkpoint == SHIPPED:
        return None
    checkpoint_file(checkpoint)
    return checkpoint


class Checkpoint(NamedTuple):
    """A loaded checkpoint: the network (eval mode), its metadata and its output conventions."""

    net: VGNNet
    metadata: dict
    conventions: Conventions


def save_checkpoint(path: str | os.PathLike, net: VGNNet, metadata: dict | None = None,
                    conventions: Conventions | None = None) -> Path:
    """Write ``net`` to ``path`` atomically (a temp file renamed into place); returns the path.

    ``metadata`` must be JSON-serialisable (training config, data counts, metrics, ...).
    ``conventions`` (default: ours, for the network's input mapping) must name the network's
    input mapping.
    """
    path = Path(path)
    conventions = conventions or conventions_for(net.input_mapping)
    if conventions.input_mapping != net.input_mapping:
        raise InputError(f"checkpoint {path}: conventions name input mapping {conventions.input_mapping!r} "
                         f"but the network reads {net.input_mapping!r}; pass matching conventions")
    try:  # the round trip also turns numpy float scalars into floats that weights_only can load
        metadata = json.loads(json.dumps(dict(metadata or {})))
    except TypeError as exc:
        raise InputError(f"checkpoint metadata for {path} must be JSON-serialisable: {exc}") from exc
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "architecture": architecture(net.input_mapping),
        "conventions": conventions.record(),
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "metadata": metadata,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def _how_to_get(path: Path) -> str:
    return (f"train one with `nbv-mj train --data DIR --out {path}` (grasp data from `nbv-mj datagen`), "
            "or pass the path of an existing nbv_mj VGN checkpoint")


def load_checkpoint(path: str | os.PathLike | None = None,
                    device: str | torch.device = "cpu") -> tuple[VGNNet, dict]:
    """``(net, metadata)`` of :func:`read_checkpoint`, for code that needs no conventions."""
    loaded = read_checkpoint(path, device)
    return loaded.net, loaded.metadata


def read_checkpoint(path: str | os.PathLike | None = None,
                    device: str | torch.device = "cpu") -> Checkpoint:
    """Load a checkpoint (default: the shipped weights) into a :class:`VGNNet` in eval mode.

    Raises :class:`InputError` naming the file when it is missing, unreadable (truncated or
    garbage), not a VGN checkpoint, of another format version, for another architecture, or
    with a conventions record that is malformed or contradicts its architecture.
    """
    path = default_checkpoint_path() if path is None else Path(path)
    dev = resolve_device(device)
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise InputError(f"VGN checkpoint {path} {what}; {_how_to_get(path)}")
    try:
        payload = torch.load(path, map_location=dev, weights_only=True)
    except Exception as exc:  # torch raises several types (UnpicklingError, RuntimeError, EOFError)
        raise InputError(f"VGN checkpoint {path} is corrupt or truncated and cannot be read "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                         f"re-copy the file or {_how_to_get(path)}") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise InputError(f"{path} is not an nbv_mj VGN checkpoint (format {found!r}, expected {FORMAT!r}); "
                         f"{_how_to_get(path)}")
    if payload.get("version") not in _READS:
        raise InputError(f"VGN checkpoint {path} has format version {payload.get('version')!r} but this code "
                         f"reads versions {', '.join(map(str, _READS))}; use the nbv_mj release that wrote it "
                         "or retrain")
    arch = payload.get("architecture") or {}
    mapping = next((m for m, text in INPUT_MAPPINGS.items() if arch.get("input_mapping") == text), None)
    if mapping is None or arch != architecture(mapping):
        diff = sorted(k for k in set(ARCHITECTURE) | set(arch)
                      if arch.get(k) != ARCHITECTURE.get(k) and (k != "input_mapping" or mapping is None))
        raise InputError(f"VGN checkpoint {path} is for another architecture (differs in {diff}); "
                         f"this code builds {ARCHITECTURE['name']!r}; retrain with this code")
    conventions = _conventions(payload, mapping, path)
    net = VGNNet(mapping)
    try:
        net.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise InputError(f"VGN checkpoint {path} has weights that do not fit {ARCHITECTURE['name']!r} "
                         f"({str(exc).splitlines()[0]}); the file is damaged, retrain or re-copy it") from exc
    return Checkpoint(net.to(dev).eval(), dict(payload.get("metadata") or {}), conventions)


def _conventions(payload: dict, mapping: str, path: Path) -> Conventions:
    """The conventions a payload records (ours for version 1), checked against its architecture."""
    if payload["version"] == 1:
        return conventions_for(mapping)
    conventions = Conventions.from_record(payload.get("conventions"), f"VGN checkpoint {path}")
    arch = payload["architecture"]
    clash = [k for k in ("input_mapping", "quaternion_order", "width_unit")
             if (mapping if k == "input_mapping" else arch.get(k)) != getattr(conventions, k)]
    if clash:
        raise InputError(f"VGN checkpoint {path}: its conventions and architecture disagree on {clash}; "
                         "the file is damaged, re-import or re-save it")
    return conventions
