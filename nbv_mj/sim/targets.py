"""Target selection as in the paper: the object with the fewest visible pixels in the initial
view."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nbv_mj.errors import NbvError
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.simulation import Simulation


@dataclass(frozen=True)
class TargetChoice:
    """The chosen target, its ground-truth box (base frame) and every object's pixel count."""

    name: str
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    visible_pixels: dict[str, int]


def visible_pixels(sim: Simulation, segmentation: np.ndarray) -> dict[str, int]:
    """Pixels of each scene object in a body-id segmentation image."""
    ids, counts = np.unique(segmentation, return_counts=True)
    by_id = dict(zip(ids.tolist(), counts.tolist()))
    return {name: int(by_id.get(bid, 0)) for name, bid in sim.object_body_ids.items()}


def select_target(sim: Simulation, camera: DepthCamera, min_pixels: int = 100) -> TargetChoice:
    """Pick the least visible object that still shows at least ``min_pixels`` pixels."""
    counts = visible_pixels(sim, camera.render_segmentation(sim.data))
    candidates = {n: c for n, c in counts.items() if c >= min_pixels}
    if not candidates:
        raise NbvError(f"no object shows at least {min_pixels} pixels in the initial view "
                       f"(counts: {counts}); move the camera or lower min_pixels")
    name = min(candidates, key=lambda n: (candidates[n], n))
    lo, hi = sim.object_bbox(name)
    return TargetChoice(name, lo, hi, counts)
