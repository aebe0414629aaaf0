"""VGN detection: the inference class and step 5 of the post-processing, the grasp poses.

Detection follows VGN's published procedure, on whichever device holds the volumes: steps 1-4
(smoothing, the surface mask, the threshold, NMS) are :mod:`nbv_mj.grasping.postprocess`'s. Where
VGN-family checkpoints differ (the mask of step 2, the poses of step 5) detection applies the
checkpoint's :class:`~nbv_mj.grasping.conventions.Conventions`.

5. **Poses**: position = voxel centre ``(idx + 0.5) * voxel_size`` in the task frame,
   orientation from the predicted quaternion (both through the checkpoint's conventions:
   :meth:`~nbv_mj.grasping.conventions.Conventions.tcp_poses`), then
   ``T_base_task @ T_task_tcp``; sorted by decreasing quality.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from nbv_mj.errors import InputError
from nbv_mj.geometry import check_rigid
from nbv_mj.grasping.checkpoint import read_checkpoint
from nbv_mj.grasping.conventions import OURS, Conventions, conventions_for
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.grasping.network import (
    DEFAULT_VOXEL_SIZE,
    GRID_SIZE,
    FoldedVGN,
    VGNNet,
    VGNOutput,
    check_tsdf,
    resolve_device,
    split_heads,
    tsdf_to_network_input,
)
from nbv_mj.grasping.postprocess import (
    DetectionConfig,
    as_tensor,
    ranked_maxima,
    scored_quality,
    select_smoothed,
    select_voxels,
    surface_mask,
    width_outside,
)


@dataclass(frozen=True)
class QualityGrid:
    """An update's Gaussian-smoothed dense quality and the :func:`surface_mask` it was detected
    in, both ``(40, 40, 40)`` tensors on the detection's device.

    The numpy copies (``smoothed``, ``surface``, ``masked()``) are made on first use, so an
    update on a GPU that only runs the stop test never brings the grids to the host.
    """

    smoothed_torch: Tensor
    surface_torch: Tensor

    @functools.cached_property
    def smoothed(self) -> np.ndarray:
        """The smoothed quality as numpy (copied once)."""
        return self.smoothed_torch.cpu().numpy()

    @functools.cached_property
    def surface(self) -> np.ndarray:
        """The surface mask as numpy (copied once)."""
        return self.surface_torch.cpu().numpy()

    def masked_torch(self) -> Tensor:
        """The smoothed quality with 0 outside the surface mask, on the device: the quality the
        authors' stable-grasp test averages."""
        return torch.where(self.surface_torch, self.smoothed_torch, 0.0)

    def masked(self) -> np.ndarray:
        """:meth:`masked_torch` as numpy."""
        return np.where(self.surface, self.smoothed, 0.0)


def grasps_from_voxels(idx: Tensor, score: Tensor, quaternion: Tensor, width: Tensor,
                       T_base_task: np.ndarray, voxel_size: float,
                       conventions: Conventions = OURS) -> list[Grasp]:
    """Step 5: build :class:`Grasp` objects from voxel indices, scores, the network's quaternions and
    widths (m), decoded by the checkpoint's ``conventions``."""
    # One device-to-host copy for all of it (float64 holds the indices and float32s exactly).
    rows = torch.cat([idx.double(), quaternion.double(), score.double()[:, None], width.double()[:, None]],
                     dim=1).cpu().numpy()
    return grasps_from_rows(rows, T_base_task, voxel_size, conventions)


def grasps_from_rows(rows: np.ndarray, T_base_task: np.ndarray, voxel_size: float,
                     conventions: Conventions = OURS) -> list[Grasp]:
    """Step 5 on ``(N, 9)`` float64 rows ``[i, j, k, qx, qy, qz, qw, score, width]``, best first."""
    idx_np = rows[:, :3].astype(np.int64)
    n = idx_np.shape[0]
    T = conventions.tcp_poses(idx_np, rows[:, 3:7], voxel_size)
    T_base = T_base_task @ T
    score_np, width_np = rows[:, 7], rows[:, 8]
    return [Grasp(T[i], T_base[i], float(width_np[i]), float(score_np[i]), tuple(int(v) for v in idx_np[i]))
            for i in range(n)]


def _check_voxel_size(voxel_size: float) -> float:
    number = isinstance(voxel_size, (int, float, np.floating))
    if not (number and math.isfinite(voxel_size) and voxel_size > 0):
        raise InputError(f"voxel_size must be a positive number of metres, got {voxel_size!r}")
    return float(voxel_size)


def _check_outputs(outputs) -> VGNOutput:
    try:
        quality, rotation, width = outputs
    except (TypeError, ValueError) as exc:
        raise InputError("outputs must be (quality, rotation, width) as returned by VGN.predict") from exc
    grid = (GRID_SIZE,) * 3
    for name, arr, shape in (("quality", quality, grid), ("rotation", rotation, (4, *grid)),
                             ("width", width, grid)):
        got = tuple(getattr(arr, "shape", ()))
        if got != shape:
            raise InputError(f"outputs.{name} must have shape {shape}, got {got}; pass VGN.predict's "
                             "result for one scene")
    return VGNOutput(quality, rotation, width)


@torch.inference_mode()
def detect_grasps(outputs, values, weights, T_base_task, voxel_size: float,
                  config: DetectionConfig | None = None, conventions: Conventions = OURS) -> list[Grasp]:
    """Grasps from dense network outputs (``VGN.predict``'s, width in metres), best first.

    Args:
        outputs: ``(quality (40,40,40), rotation (4,40,40,40) xyzw, width (40,40,40) metres)``.
        values, weights: The TSDF the outputs were computed from (kernels' convention).
        T_base_task: 4x4 pose of the task frame (TSDF min corner) in the base frame.
        voxel_size: Edge of one voxel in metres.
        config: Post-processing parameters (defaults: :class:`DetectionConfig`).
        conventions: The network's (:attr:`VGN.conventions`).
    """
    config = config or DetectionConfig()
    check_tsdf(values, weights)
    quality, rotation, width = _check_outputs(outputs)
    T_base_task = check_rigid(T_base_task, "T_base_task")
    voxel_size = _check_voxel_size(voxel_size)
    dev = quality.device if isinstance(quality, Tensor) else torch.device("cpu")
    quality, rotation, width = (as_tensor(a, dev).float() for a in (quality, rotation, width))
    values, weights = as_tensor(values, dev).float(), as_tensor(weights, dev).float()

    def gather_width(i: Tensor) -> Tensor:
        return width[i[:, 0], i[:, 1], i[:, 2]]

    idx, score = select_voxels(quality, values, weights, config, gather_width, conventions)
    quat = rotation[:, idx[:, 0], idx[:, 1], idx[:, 2]].T
    return grasps_from_voxels(idx, score, quat, gather_width(idx), T_base_task, voxel_size, conventions)


class VGN:
    """VGN inference: dense prediction and fast grasp detection on CPU or CUDA.

    Args:
        checkpoint: Checkpoint path; None loads the shipped ``assets/weights/vgn.pt``.
        device: ``"cpu"``, ``"cuda"`` or ``"auto"``.

    Inference uses :attr:`folded`, a :class:`FoldedVGN` of :attr:`network` (an exact rewrite
    with ~5x fewer multiply-adds), under ``torch.inference_mode``. :meth:`detect` evaluates
    only the quality head densely and the width/orientation heads at the few voxels
    post-processing needs. ``metadata`` is the checkpoint's training record, ``conventions``
    what its outputs mean (:mod:`nbv_mj.grasping.conventions`), applied by every detection.
    """

    def __init__(self, checkpoint: str | os.PathLike | None = None,
                 device: str | torch.device = "cpu") -> None:
        net, self.metadata, self.conventions = read_checkpoint(checkpoint, device)
        self._setup(net)

    @classmethod
    def from_network(cls, net: VGNNet, device: str | torch.device = "cpu") -> VGN:
        """Wrap an in-memory network (e.g. fresh from training) without a checkpoint file."""
        self = cls.__new__(cls)
        self.metadata, self.conventions = {}, conventions_for(net.input_mapping)
        self._setup(net.to(resolve_device(device)))
        return self

    def _setup(self, net: VGNNet) -> None:
        self.network = net.eval()
        self.device = next(net.parameters()).device
        with torch.no_grad():  # fold once; the folded weights are constants for inference
            self.folded = FoldedVGN(self.network)
        self._graphs: dict = {}  # CUDA: (config, voxel size) -> GraphedDetection

    def _input(self, values, weights) -> tuple[Tensor, Tensor, Tensor]:
        check_tsdf(values, weights)
        v = as_tensor(values, self.device).float()
        w = as_tensor(weights, self.device).float()
        return tsdf_to_network_input(v, w, self.network.input_mapping)[None, None], v, w

    def predict(self, values, weights, voxel_size: float = DEFAULT_VOXEL_SIZE) -> VGNOutput:
        """Dense outputs as float32 numpy: quality (40,40,40), rotation (4,40,40,40) xyzw, width in
        metres (40,40,40), for a TSDF in the kernels' convention with the given voxel size."""
        voxel_size = _check_voxel_size(voxel_size)
        with torch.inference_mode():
            x, _, _ = self._input(values, weights)
            out = split_heads(self.folded.dense(self.folded.coarse_features(x))[0], dim=0)
            return VGNOutput(out.quality.cpu().numpy(), out.rotation.cpu().numpy(),
                             (out.width * voxel_size).cpu().numpy())

    def detect(self, values, weights, T_base_task, voxel_size: float,
               config: DetectionConfig | None = None) -> list[Grasp]:
        """Grasps for one TSDF, best first; same result as ``detect_grasps(predict(...), ...)``."""
        return self._start(values, weights, T_base_task, voxel_size, config)()[0]

    def detect_with_quality(self, values, weights, T_base_task, voxel_size: float,
                            config: DetectionConfig | None = None) -> Detection:
        """:meth:`detect` plus the smoothed dense quality and the surface mask it was detected in
        (the per-update grid the policy's stability criterion averages), and what more grasps
        are read from (:meth:`Detection.best_where`)."""
        return self.start_detection(values, weights, T_base_task, voxel_size, config).result()

    def start_detection(self, values, weights, T_base_task, voxel_size: float,
                        config: DetectionConfig | None = None) -> PendingDetection:
        """:meth:`detect_with_quality`, begun: on CUDA the detection's graph is on its way when
        this returns and the host is free until :meth:`PendingDetection.result` waits for it
        (read it before the next detection starts, which reuses the graph's buffers); on a CPU
        all the work is ``result``'s."""
        return PendingDetection(self._start(values, weights, T_base_task, voxel_size, config))

    def _start(self, values, weights, T_base_task, voxel_size: float,
               config: DetectionConfig | None) -> Callable[[], tuple[list[Grasp], Tensor, Tensor, DetectionPass]]:
        """Check the pose and voxel size and begin; the call returned finishes the detection."""
        config = config or DetectionConfig()
        T_base_task = check_rigid(T_base_task, "T_base_task")
        voxel_size = _check_voxel_size(voxel_size)
        if self.device.type == "cuda":  # one graph launch instead of ~100 small ones
            with torch.inference_mode():
                graphed = self._graphed(config, voxel_size)
                graphed.launch(values, weights)

            def read_graph() -> tuple[list[Grasp], Tensor, Tensor, DetectionPass]:
                with torch.inference_mode():
                    rows, q, surface = graphed.read()
                    # the dense heads, copied before the next replay overwrites them
                    rest = DensePass(q, graphed.outputs.rotation.clone(), graphed.outputs.width.clone(),
                                     T_base_task, voxel_size, config, self.conventions)
                    return grasps_from_rows(rows, T_base_task, voxel_size, self.conventions), q, surface, rest

            return read_graph

        def run_sparse() -> tuple[list[Grasp], Tensor, Tensor, DetectionPass]:
            with torch.inference_mode():
                x, v, w = self._input(values, weights)
                coarse, quality = self.quality_volume(x)
                # once: the grasps and the grid share it
                q = scored_quality(quality.float(), config.sigma, self.conventions.quality_logit_offset)
                surface = surface_mask(v, w, config, self.conventions)
                rest = SparsePass(self, coarse, q, T_base_task, voxel_size, config)
                grasps = self.grasps_from_quality(coarse, q, surface, T_base_task, voxel_size, config)
                return grasps, q, surface, rest

        return run_sparse

    def _graphed(self, config: DetectionConfig, voxel_size: float):
        """The :class:`~nbv_mj.grasping.graphed.GraphedDetection` of this network, config and voxel
        size, captured on first use."""
        from nbv_mj.grasping.graphed import GraphedDetection  # it builds on this module's steps

        key = (config, voxel_size)
        if key not in self._graphs:
            self._graphs[key] = GraphedDetection(self.folded, self.conventions, config, voxel_size, self.device)
        return self._graphs[key]

    def quality_volume(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Folded trunk features ``(1, 16, 20, 20, 20)`` and the dense ``(40, 40, 40)`` quality for a
        ``(1, 1, 40, 40, 40)`` network input (call under ``torch.inference_mode``)."""
        coarse = self.folded.coarse_features(x)
        return coarse, torch.sigmoid(self.folded.dense(coarse, ("quality",))[0, 0])

    def postprocess(self, coarse: Tensor, quality: Tensor, values: Tensor, weights: Tensor,
                    T_base_task: np.ndarray, voxel_size: float, config: DetectionConfig) -> list[Grasp]:
        """Detection steps 1-5 on :meth:`quality_volume`'s outputs, with the width and orientation
        heads evaluated only at the voxels that need them (checked inputs, inference mode)."""
        return self.grasps_from_quality(coarse, scored_quality(quality.float(), config.sigma,
                                                               self.conventions.quality_logit_offset),
                            surface_mask(values, weights, config, self.conventions), T_base_task, voxel_size,
                            config)

    def grasps_from_quality(self, coarse: Tensor, smoothed: Tensor, surface: Tensor,
                            T_base_task: np.ndarray, voxel_size: float,
                            config: DetectionConfig) -> list[Grasp]:
        """Steps 3-5 of :meth:`postprocess` on the smoothed quality and the surface mask (the sparse
        pass: the width and orientation heads only where a voxel passes)."""

        def heads_at(i: Tensor, names: tuple[str, ...]) -> Tensor:
            return self.folded.heads_at(coarse, F.pad(i, (1, 0)), names)  # batch column 0

        def width_at(i: Tensor) -> Tensor:
            return heads_at(i, ("width",))[:, 0] * voxel_size

        idx, score = select_smoothed(smoothed, surface, config, width_at)
        raw = heads_at(idx, ("rotation", "width"))
        quat = F.normalize(raw[:, :4], dim=1)
        return grasps_from_voxels(idx, score, quat, raw[:, 4] * voxel_size, T_base_task, voxel_size,
                                  self.conventions)


class DetectionPass:
    """What one detection pass computed that further grasps are read from."""

    config: DetectionConfig

    def grasps(self, surface: Tensor, config: DetectionConfig) -> list[Grasp]:
        """Steps 3-5 of the pass on its smoothed quality, in ``surface``, by ``config``."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class SparsePass(DetectionPass):
    """The CPU pass: the trunk's features, whose heads are evaluated where grasps are read."""

    vgn: VGN
    coarse: Tensor
    smoothed: Tensor
    T_base_task: np.ndarray
    voxel_size: float
    config: DetectionConfig

    def grasps(self, surface: Tensor, config: DetectionConfig) -> list[Grasp]:
        return self.vgn.grasps_from_quality(self.coarse, self.smoothed, surface, self.T_base_task,
                                            self.voxel_size, config)


@dataclass(frozen=True, eq=False)
class DensePass(DetectionPass):
    """The CUDA graph's pass: every head dense (:mod:`nbv_mj.grasping.graphed`)."""

    smoothed: Tensor
    rotation: Tensor  # (4, 40, 40, 40) unit quaternions, xyzw
    width: Tensor  # metres
    T_base_task: np.ndarray
    voxel_size: float
    config: DetectionConfig
    conventions: Conventions = OURS  # the checkpoint's, for step 5

    def grasps(self, surface: Tensor, config: DetectionConfig) -> list[Grasp]:
        keep = surface & (self.smoothed >= config.threshold) & ~width_outside(self.width, config)
        idx, score = ranked_maxima(torch.where(keep, self.smoothed, 0.0), config)
        i, j, k = idx[:, 0], idx[:, 1], idx[:, 2]
        return grasps_from_voxels(idx, score, self.rotation[:, i, j, k].T, self.width[i, j, k], self.T_base_task,
                                  self.voxel_size, self.conventions)


@dataclass(frozen=True, eq=False)
class Detection:
    """One detection pass: its grasps (best first) and quality grid, and what the pass computed,
    from which :meth:`best_where` reads more grasps without another pass."""

    grasps: list[Grasp]
    quality: QualityGrid
    _pass: DetectionPass

    def best_where(self, accept: Callable[[Grasp], bool],
                   voxels: tuple[slice, slice, slice]) -> Grasp | None:
        """The highest-quality grasp with its TCP in ``voxels`` that ``accept`` takes, whatever
        its quality (the threshold at 0) and without NMS, since a better grasp beside the region
        would suppress every grasp in it; the width filter still applies."""
        config = replace(self._pass.config, threshold=0.0, nms_window=1, max_grasps=None)
        surface = self.quality.surface_torch
        with torch.inference_mode():
            region = torch.zeros_like(surface)
            region[voxels] = True
            grasps = self._pass.grasps(surface & region, config)
        return next((g for g in grasps if accept(g)), None)


class PendingDetection:
    """A detection begun by :meth:`VGN.start_detection`; :meth:`result` finishes it, once."""

    def __init__(self, finish: Callable[[], tuple[list[Grasp], Tensor, Tensor, DetectionPass]]) -> None:
        self._finish = finish

    def result(self) -> Detection:
        """The detection, waiting for the device where it still runs."""
        grasps, smoothed, surface, rest = self._finish()
        return Detection(grasps, QualityGrid(smoothed, surface), rest)
