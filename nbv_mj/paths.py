"""Locate the files under ``assets/`` in editable and wheel installs alike."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def asset_path(*parts: str) -> Path:
    """Absolute path of ``assets/<parts...>`` (installed as the ``nbv_mj.assets`` package data)."""
    root = Path(str(resources.files("nbv_mj.assets")))
    return root.joinpath(*parts)
