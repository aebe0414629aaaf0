"""Warp kernels (installed as ``nbv_mj.kernels``): TSDF fusion and rear-side information gain.

Both run on ``cpu`` and ``cuda`` devices; ``kernels.reference`` holds the numpy references the
tests compare them with. See ``kernels.tsdf`` for the grid convention and
``kernels.information_gain`` for the exact gain rule.
"""

from nbv_mj.kernels.information_gain import RearSideGain, rear_side_gain
from nbv_mj.kernels.tsdf import TSDFVolume, surface_points

__all__ = ["RearSideGain", "TSDFVolume", "rear_side_gain", "surface_points"]
