"""The paper's workspace: a 0.3 m cube on the table in front of the robot (base frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nbv_mj.errors import InputError


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned workspace box in the base frame; the table top is at z = 0."""

    lower: tuple[float, float, float] = (0.35, -0.15, 0.0)
    upper: tuple[float, float, float] = (0.65, 0.15, 0.3)

    @property
    def size(self) -> float:
        return float(self.upper[0] - self.lower[0])

    @property
    def centre(self) -> np.ndarray:
        return (np.asarray(self.lower) + np.asarray(self.upper)) / 2.0

    def contains(self, point: npt.ArrayLike, margin: float = 0.0) -> bool:
        """True if ``point`` lies inside the box grown by ``margin`` metres on every side."""
        p = np.asarray(point, dtype=np.float64)
        return bool(np.all(p >= np.asarray(self.lower) - margin)
                    and np.all(p <= np.asarray(self.upper) + margin))

    def check_bbox(self, bbox_min: npt.ArrayLike, bbox_max: npt.ArrayLike, margin: float = 0.05,
                   name: str = "bbox") -> tuple[np.ndarray, np.ndarray]:
        """Validate a target box: finite, non-empty, and inside the workspace (plus ``margin``)."""
        lo = np.asarray(bbox_min, dtype=np.float64).reshape(-1)
        hi = np.asarray(bbox_max, dtype=np.float64).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise InputError(f"{name} corners must be 3-vectors, got {lo.shape} and {hi.shape}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"{name} contains NaN or inf: min={lo.tolist()} max={hi.tolist()}")
        if np.any(hi - lo <= 1e-4):
            raise InputError(f"{name} is empty or inverted (max must exceed min on every axis): "
                             f"min={lo.round(4).tolist()} max={hi.round(4).tolist()}")
        if not (self.contains(lo, margin) and self.contains(hi, margin)):
            raise InputError(f"{name} min={lo.round(3).tolist()} max={hi.round(3).tolist()} lies "
                             f"outside the workspace {list(self.lower)}..{list(self.upper)} "
                             f"(margin {margin} m); "
                             "give the box in the robot base frame, in metres")
        return lo, hi


WORKSPACE = Workspace()
