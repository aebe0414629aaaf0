"""Detection on a CUDA GPU as one captured CUDA graph: one launch per update instead of ~100.

On a GPU each small torch op costs the host more than the device spends on it: the CPU path's
~130 launching ops (the sparse heads' index arithmetic, the filters) took milliseconds of host
time for microseconds of GPU work. Every step of detection but the last has fixed shapes once
the width and orientation heads are evaluated densely, which a GPU does in one convolution:

- :func:`dense_detection`: the input check's extrema, the input mapping, the folded network with
  all heads dense, smoothing, the surface mask, the threshold, the width filter, the NMS mask
  and every voxel ranked, the maxima first and best first, with its orientation and width, all
  on fixed-shape tensors;
- :func:`read_ranked`: the extrema and the maxima's count in one small copy to the host, then
  the maxima's rows in a second (how many there are is known only after the graph).

:class:`GraphedDetection` captures the first once per network, config and voxel size, and per
update copies the TSDF into the graph's input buffers and replays it (:meth:`~GraphedDetection.launch`,
which returns at once), then runs the second (:meth:`~GraphedDetection.read`, which waits). The
results equal the CPU's sparse path up to float rounding (the heads are the same weights,
gathered after a dense convolution instead of evaluated per voxel).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from nbv_mj.grasping.conventions import Conventions
from nbv_mj.grasping.postprocess import (
    DetectionConfig,
    as_tensor,
    nms_maxima,
    scored_quality,
    surface_mask,
    width_outside,
)
from nbv_mj.grasping.network import (
    GRID_SIZE,
    FoldedVGN,
    check_tsdf_layout,
    check_tsdf_statistics,
    split_heads,
    statistics_from_extrema,
    tsdf_extrema,
    tsdf_to_network_input,
)


class DenseDetection(NamedTuple):
    """The fixed-shape results of detection steps 1-4 (grids ``(40, 40, 40)``)."""

    smoothed: Tensor  # the smoothed quality
    surface: Tensor  # the surface mask
    quality: Tensor  # the smoothed quality where it passes the mask, threshold and width filter, else 0
    maxima: Tensor  # bool: the NMS maxima of ``quality``
    rotation: Tensor  # (4, 40, 40, 40) unit quaternions, xyzw
    width: Tensor  # metres
    summary: Tensor  # (5,) the TSDF's value and weight extrema (the input check's), then the number of maxima
    ranked: Tensor  # (64000, 9) float32 rows [i, j, k, qx, qy, qz, qw, quality, width], maxima best first


def dense_detection(folded: FoldedVGN, values: Tensor, weights: Tensor, conventions: Conventions,
                    config: DetectionConfig, voxel_size: float) -> DenseDetection:
    """Detection steps 1-4 with every head dense: no op whose output size depends on the data."""
    extrema = tsdf_extrema(values, weights)
    x = tsdf_to_network_input(values, weights, conventions.input_mapping)[None, None]
    out = split_heads(folded.dense(folded.coarse_features(x))[0], dim=0)
    smoothed = scored_quality(out.quality.float(), config.sigma, conventions.quality_logit_offset)
    surface = surface_mask(values, weights, config, conventions)
    width = out.width * voxel_size
    quality = torch.where(surface & (smoothed >= config.threshold) & ~width_outside(width, config), smoothed, 0.0)
    maxima = nms_maxima(quality, config)
    summary = torch.cat([extrema, maxima.sum()[None].to(extrema.dtype)])
    return DenseDetection(smoothed, surface, quality, maxima, out.rotation, width, summary,
                          _ranked_rows(quality, maxima, out.rotation, width))


def _ranked_rows(quality: Tensor, maxima: Tensor, rotation: Tensor, width: Tensor) -> Tensor:
    """Every voxel's row, the maxima first in
    :func:`~nbv_mj.grasping.postprocess.ranked_maxima`'s order (quality descending,
    ties in index order), by one sort of keys that are all distinct."""
    n, (_, nj, nk) = quality.numel(), quality.shape
    flat = torch.arange(n, device=quality.device)
    # Non-negative float32s order as their bit patterns do; the index below breaks the ties.
    bits = quality.reshape(-1).view(torch.int32).long()
    order = torch.argsort(torch.where(maxima.reshape(-1), bits * n + (n - 1 - flat), -1), descending=True)
    ijk = torch.stack([order // (nj * nk), order // nk % nj, order % nk], dim=1).float()
    return torch.cat([ijk, rotation.reshape(4, -1)[:, order].T, quality.reshape(-1)[order, None],
                      width.reshape(-1)[order, None]], dim=1)


def read_ranked(dense: DenseDetection, config: DetectionConfig) -> tuple[list[float], np.ndarray]:
    """The TSDF's four extrema, and step 5's float64 rows of the maxima (best first, at most
    ``max_grasps``): the two copies to the host that a detection needs."""
    *extrema, count = dense.summary.tolist()
    n = int(count) if config.max_grasps is None else min(int(count), config.max_grasps)
    return extrema, dense.ranked[:n].cpu().numpy().astype(np.float64)


class GraphedDetection:
    """:func:`dense_detection` captured as a CUDA graph on ``device``, for one network, its
    checkpoint's conventions, a config and a voxel size (call under ``torch.inference_mode``)."""

    def __init__(self, folded: FoldedVGN, conventions: Conventions, config: DetectionConfig, voxel_size: float,
                 device: torch.device) -> None:
        self.config = config
        self.values = torch.zeros((GRID_SIZE,) * 3, device=device)
        self.weights = torch.zeros((GRID_SIZE,) * 3, device=device)

        def run() -> DenseDetection:
            return dense_detection(folded, self.values, self.weights, conventions, config, voxel_size)

        # Warm up on a side stream first, as capture requires: it fills the lazy caches (the
        # Gaussian matrix, the heads' folded weights) and lets cuDNN settle on its kernels.
        side = torch.cuda.Stream(device)
        side.wait_stream(torch.cuda.current_stream(device))
        with torch.cuda.stream(side):
            for _ in range(3):
                run()
        torch.cuda.current_stream(device).wait_stream(side)
        self.graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(self.graph):
            self.outputs = run()

    def launch(self, values, weights) -> None:
        """Start detecting in a TSDF (its layout checked here): the copies into the graph's input
        buffers and the replay are queued on the GPU, and the host goes on. :meth:`read` the
        results before the next launch, which overwrites them."""
        check_tsdf_layout(values, weights)
        self.values.copy_(as_tensor(values, self.values.device))
        self.weights.copy_(as_tensor(weights, self.weights.device))
        self.graph.replay()

    def read(self) -> tuple[np.ndarray, Tensor, Tensor]:
        """The launched detection's grasp rows (:func:`read_ranked`, step 5's input), waiting for
        the GPU, and copies of the smoothed quality and the surface mask (the graph's own buffers
        change at the next launch); raises if the TSDF's values fail the input check."""
        out = self.outputs
        extrema, rows = read_ranked(out, self.config)
        check_tsdf_statistics(*statistics_from_extrema(*extrema))
        return rows, out.smoothed.clone(), out.surface.clone()

    def __call__(self, values, weights) -> tuple[np.ndarray, Tensor, Tensor]:
        """:meth:`launch` then :meth:`read`."""
        self.launch(values, weights)
        return self.read()
