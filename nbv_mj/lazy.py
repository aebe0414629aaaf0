"""Package faces whose names import their module on first use (PEP 562).

A package's ``__init__`` lists its public names and the module each lives in; a name is
imported when it is first read, so importing one light module of the package (or the package
itself) never loads what the other modules need (torch, MuJoCo, Warp).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, module_of: Mapping[str, str]) -> tuple[list[str], Callable[[str], Any]]:
    """``__all__`` and the module ``__getattr__`` of ``package``.

    Args:
        package: the package's ``__name__``.
        module_of: each public name and the submodule (relative to ``package``) that defines it.

    Use: ``__all__, __getattr__ = lazy_exports(__name__, {"Name": "module", ...})``.
    """
    table = dict(module_of)

    def __getattr__(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{table[name]}"), name)

    return sorted(table), __getattr__
