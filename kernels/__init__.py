"""Warp kernels (installed as ``nbv_mj.kernels``): TSDF fusion, rear-side information gain and
the hand check of grasp approaches.

All run on ``cpu`` and ``cuda`` devices; ``kernels.numpy_tsdf`` and ``kernels.reference`` hold
the numpy references the tests compare them with. See ``kernels.tsdf`` for the grid convention
and ``kernels.information_gain`` for the exact gain rule.

The public names resolve on first use, so that ``kernels.numpy_tsdf`` imports on machines
without Warp.
"""

from __future__ import annotations

import importlib
from typing import Any

_MODULE_OF = {
    "HandClearance": "hand_clearance",
    "NumpyTSDF": "numpy_tsdf",
    "RearSideGain": "information_gain",
    "TSDFVolume": "tsdf",
    "rear_side_gain": "information_gain",
    "surface_points": "numpy_tsdf",
}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_MODULE_OF[name]}"), name)
