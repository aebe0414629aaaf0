"""Build a scene, pick its target from the initial view and save what the camera saw."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image

from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.scenes.make import make_scene
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import select_target


def save_depth_png(path: Path, depth: np.ndarray) -> None:
    """16-bit PNG of depth in millimetres (0 = no measurement), lossless to 1 mm."""
    Image.fromarray(np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)).save(path)


def save_segmentation_png(path: Path, segmentation: np.ndarray, sim: Simulation) -> None:
    """8-bit label PNG: 0 background/robot/table, k = k-th scene object (scene order)."""
    labels = np.zeros(segmentation.shape, dtype=np.uint8)
    for k, bid in enumerate(sim.object_body_ids.values(), start=1):
        labels[segmentation == bid] = k
    Image.fromarray(labels).save(path)


def snapshot_scene(kind_or_file: str, seed: int, out: Path, objects: str | None = None) -> Scene:
    """Write ``scene.json``, ``depth.png`` and ``segmentation.png`` for one seeded scene."""
    scene, models = make_scene(kind_or_file, seed, objects)
    sim = Simulation(scene, models)
    with DepthCamera(sim.model, intrinsics=sim.intrinsics) as camera:
        seg = camera.render_segmentation(sim.data)
        depth = camera.render_depth(sim.data)
        if scene.target is not None:
            lo, hi = sim.object_bbox(scene.target)
            target = scene.target
        else:
            choice = select_target(sim, camera)
            target, lo, hi = choice.name, choice.bbox_min, choice.bbox_max
    scene = replace(scene, target=target, bbox_min=tuple(lo.tolist()), bbox_max=tuple(hi.tolist()))
    out.mkdir(parents=True, exist_ok=True)
    scene.save(out / "scene.json")
    save_depth_png(out / "depth.png", depth)
    save_segmentation_png(out / "segmentation.png", seg, sim)
    return scene
