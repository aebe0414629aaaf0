"""The paper's three stopping criteria (Sec. III-C)."""

from __future__ import annotations

from collections import deque

import numpy as np


class QualityHistory:
    """The last ``window`` smoothed quality grids, for the moving-average stability test."""

    def __init__(self, window: int) -> None:
        self.window = window
        self._grids: deque[np.ndarray] = deque(maxlen=window)

    def push(self, quality: np.ndarray) -> None:
        self._grids.append(quality)

    def __len__(self) -> int:
        return len(self._grids)

    def mean_at(self, voxel: tuple[int, int, int]) -> float:
        """Mean quality at ``voxel`` over the window (missing updates count as 0)."""
        total = sum(float(g[voxel]) for g in self._grids)
        return total / self.window


    def all_nonzero_at(self, voxel: tuple[int, int, int]) -> bool:
        """The window is full and every grid in it is non-zero at ``voxel``."""
        return len(self._grids) == self.window and all(float(g[voxel]) != 0.0 for g in self._grids)


def grasp_is_stable(history: QualityHistory, voxel: tuple[int, int, int] | None, threshold: float,
                    all_nonzero: bool = False) -> bool:
    """Moving average of the quality at the best grasp's voxel over T updates exceeds epsilon.

    ``all_nonzero`` adds the authors' code's rule: the (masked) quality at the voxel is non-zero
    in every one of the T updates.
    """
    if voxel is None or len(history) < history.window:
        return False
    return history.mean_at(voxel) > threshold and (not all_nonzero or history.all_nonzero_at(voxel))


def gain_exhausted(updates: int, window: int, best_gain: float, min_gain: float, strictly: bool = False) -> bool:
    """The best view reveals fewer than G_min voxels, once at least T updates (``strictly``:
    more than T, the authors' code, where ``updates`` counts views) have run."""
    return (updates > window if strictly else updates >= window) and best_gain < min_gain


def budget_spent(updates: int, max_updates: int) -> bool:
    """The update budget T_max is used up."""
    return updates >= max_updates
