"""Locate the files under ``assets/`` in editable and wheel installs alike, fingerprint files, and
check that an output folder can be written before a run starts."""

from __future__ import annotations

import hashlib
import tempfile
from importlib import resources
from pathlib import Path

from nbv_mj.errors import InputError


def asset_path(*parts: str) -> Path:
    """Absolute path of ``assets/<parts...>`` (installed as the ``nbv_mj.assets`` package data)."""
    root = Path(str(resources.files("nbv_mj.assets")))
    return root.joinpath(*parts)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (what results and dataset manifests record of their inputs)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def writable_folder(folder: Path, what: str) -> Path:
    """Create ``folder`` if needed and check a file can be written there, before any episode runs."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise InputError(f"{what} {folder} is not writable ({err.strerror or err}); choose another folder") from None
    return folder
