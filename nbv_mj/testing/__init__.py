"""Fixtures shipped for tests and benchmarks: simulated peers of the Franka and RealSense drivers
(``hardware_peers``) and the kernels' box scene (``box_scene``).

The public names resolve on first use, so that the hardware tests, which need the peers, never
load MuJoCo or Warp for the box scene.
"""

from __future__ import annotations

import importlib
from typing import Any

_MODULE_OF = {
    "BoxScene": "box_scene",
    "DepthRenderer": "box_scene",
    "FusedScene": "box_scene",
    "fuse_box_scene": "box_scene",
    "FrankySim": "hardware_peers",
    "SoftwareDepthCamera": "hardware_peers",
    "franky_sim_unavailable": "hardware_peers",
    "free_loopback_host": "hardware_peers",
    "realsense_unavailable": "hardware_peers",
    "time_limit": "hardware_peers",
}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_MODULE_OF[name]}"), name)
