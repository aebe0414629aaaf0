"""Locate the files under ``assets/`` in editable and wheel installs alike, and fingerprint files."""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path


def asset_path(*parts: str) -> Path:
    """Absolute path of ``assets/<parts...>`` (installed as the ``nbv_mj.assets`` package data)."""
    root = Path(str(resources.files("nbv_mj.assets")))
    return root.joinpath(*parts)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (what results and dataset manifests record of their inputs)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
