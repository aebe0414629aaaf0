"""Grasp data from VGN's own detections: the grasps a policy would execute, labelled by trials.

Datagen's usual candidates are drawn at surface points with a random roll about the approach,
so they teach the quality of *some* grasp at a voxel. The policies execute VGN's detections
instead: the local maxima of the smoothed quality above a threshold, at the predicted
orientation. Labelling exactly those (``nbv-mj datagen --proposals CKPT``) gives training data
on the grasps that detection ranks, the confident ones that fail included, for fine-tuning
the weights that proposed them.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from nbv_mj.geometry import make_pose
from nbv_mj.grasping.checkpoint import checkpoint_file
from nbv_mj.grasping.detection import VGN, DetectionConfig
from nbv_mj.grasping.grasp_trial import GraspWorld
from nbv_mj.paths import file_sha256
from nbv_mj.sim.workspace import WORKSPACE


def checkpoint_digest(checkpoint: str) -> str:
    """SHA-256 of the weights, so a dataset records which detector proposed its grasps."""
    return file_sha256(checkpoint_file(checkpoint))


@functools.lru_cache(maxsize=2)
def _detector(checkpoint: str) -> VGN:
    torch.set_num_threads(1)  # one thread per datagen worker process; they run side by side
    return VGN(checkpoint_file(checkpoint), "cpu")


def label_proposals(world: GraspWorld, values: np.ndarray, weights: np.ndarray, checkpoint: str,
                    threshold: float, max_grasps: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Detect grasps on a workspace TSDF with ``checkpoint`` and run each as one trial.

    Detection is the policies' (smoothing, mask, width check, NMS) at ``threshold``, keeping at
    most ``max_grasps``, best first. Returns what :func:`~nbv_mj.grasping.datagen.label_candidates`
    returns: ``(positions (G, 3), R_task_tcp (G, 3, 3), outcomes (G,), widths (G,))`` in the task
    frame (the workspace cube's min corner).
    """
    voxel_size = WORKSPACE.size / values.shape[0]
    grasps = _detector(checkpoint).detect(values, weights, np.eye(4), voxel_size,
                                          DetectionConfig(threshold=threshold, max_grasps=max_grasps))
    T_world_task = make_pose(np.eye(3), WORKSPACE.lower)
    results = [world.trial(T_world_task @ g.T_task_tcp) for g in grasps]
    n = len(grasps)
    return (np.array([g.T_task_tcp[:3, 3] for g in grasps]).reshape(n, 3),
            np.array([g.T_task_tcp[:3, :3] for g in grasps]).reshape(n, 3, 3),
            np.array([r.outcome for r in results], dtype=np.uint8).reshape(n),
            np.array([r.width for r in results], dtype=np.float32).reshape(n))
