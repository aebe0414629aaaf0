"""Save and load VGN checkpoints with format, version and architecture checks.

A checkpoint is a ``torch.save``-d dict::

    {"format": "nbv_mj-vgn-checkpoint", "version": 1,
     "architecture": architecture(input mapping) (nbv_mj.grasping.network),
     "state_dict": {...}, "metadata": {...}}   # metadata: JSON-like training record

Loading uses ``weights_only=True`` (no arbitrary code from pickles) and ``map_location``, so
a file written on CUDA loads on CPU and vice versa.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping.network import ARCHITECTURE, INPUT_MAPPINGS, VGNNet, architecture, resolve_device
from nbv_mj.paths import asset_path

FORMAT = "nbv_mj-vgn-checkpoint"
VERSION = 1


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


def save_checkpoint(path: str | os.PathLike, net: VGNNet, metadata: dict | None = None) -> Path:
    """Write ``net`` to ``path`` atomically (a temp file renamed into place); returns the path.

    ``metadata`` must be JSON-serialisable (training config, data counts, metrics, ...).
    """
    path = Path(path)
    try:  # the round trip also turns numpy float scalars into floats that weights_only can load
        metadata = json.loads(json.dumps(dict(metadata or {})))
    except TypeError as exc:
        raise InputError(f"checkpoint metadata for {path} must be JSON-serialisable: {exc}") from exc
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "architecture": architecture(net.input_mapping),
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
    """Load a checkpoint (default: the shipped weights) into a :class:`VGNNet` in eval mode.

    Returns ``(net, metadata)``. Raises :class:`InputError` naming the file when it is
    missing, unreadable (truncated or garbage), not a VGN checkpoint, of another format
    version, or for another architecture.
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
    if payload.get("version") != VERSION:
        raise InputError(f"VGN checkpoint {path} has format version {payload.get('version')!r} but this code "
                         f"reads version {VERSION}; use the nbv_mj release that wrote it or retrain")
    arch = payload.get("architecture") or {}
    mapping = next((m for m, text in INPUT_MAPPINGS.items() if arch.get("input_mapping") == text), None)
    if mapping is None or arch != architecture(mapping):
        diff = sorted(k for k in set(ARCHITECTURE) | set(arch)
                      if arch.get(k) != ARCHITECTURE.get(k) and (k != "input_mapping" or mapping is None))
        raise InputError(f"VGN checkpoint {path} is for another architecture (differs in {diff}); "
                         f"this code builds {ARCHITECTURE['name']!r}; retrain with this code")
    net = VGNNet(mapping)
    try:
        net.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise InputError(f"VGN checkpoint {path} has weights that do not fit {ARCHITECTURE['name']!r} "
                         f"({str(exc).splitlines()[0]}); the file is damaged, retrain or re-copy it") from exc
    return net.to(dev).eval(), dict(payload.get("metadata") or {})
