"""VGN's post-processing steps 1-4 on dense volumes, on whichever device holds them.

1. **Smooth** the quality with a Gaussian (sigma = 1 voxel, kernel radius 4 sigma, edge values
   replicated).
2. **Mask** voxels that cannot hold the TCP (the point between the fingertips, which sits at
   the object's surface or inside it). A voxel is kept when either

   * it is observed (``weight > 0``) and ``value <= front_band``: in the truncation band behind
     a surface, or at most ``front_band`` truncation distances in front of one (rims and
     edges; 2 voxels at the default 0.5 and a 4-voxel truncation), or
   * it is unobserved and within ``interior_dilation`` voxels (chessboard distance) of an
     observed voxel behind a surface: the unseen interior just past the truncation band,
     where deep grasps put the TCP.

   Free space further out and unobserved space not adjoining a seen surface get quality 0.
   (VGN's own rule, ``mask="in_front_of_surface"``: :func:`front_surface_mask`.)
3. **Threshold** (keep quality >= ``threshold``, 0.9 in the paper) and drop voxels whose
   predicted width is outside ``[min_width, max_width]``.
4. **NMS**: keep voxels equal to the maximum of their ``nms_window``^3 neighbourhood.

Both detection paths build on these: :mod:`nbv_mj.grasping.detection` (step 5, the poses, and
the inference class) and the CUDA graph of :mod:`nbv_mj.grasping.graphed`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from nbv_mj.errors import ConfigError
from nbv_mj.grasping.conventions import OURS, Conventions
from nbv_mj.grasping.network import tsdf_to_network_input

# VGN's mask, on its grid (the narrow band, in [0, 1]): keep free space in front of a surface.
VGN_FRONT = 0.5  # grid values above this are in front of a surface
VGN_INSIDE = 1e-3  # grid values in (this, VGN_FRONT) are behind one, where the dilation may not go
VGN_DILATION = 2  # iterations of a 6-connected dilation


@dataclass(frozen=True)
class DetectionConfig:
    """Post-processing parameters (VGN's defaults where the paper gives them).

    Attributes:
        threshold: Minimum smoothed quality of a grasp (paper: 0.9).
        sigma: Gaussian smoothing of the quality, in voxels (paper: 1).
        front_band: Largest TSDF value (in truncation units) of an observed voxel that may hold
            the TCP; 0.5 = up to half the truncation in front of the surface.
        interior_dilation: How far (voxels, chessboard) the mask reaches from observed voxels
            behind a surface into unobserved ones.
        nms_window: Odd side of the cubic local-maximum window, in voxels.
        min_width: Smallest accepted predicted width, metres.
        max_width: Largest accepted predicted width, metres (the Panda opens 0.08 m); None = no
            upper bound (the authors' code opens the hand fully for every width).
        max_grasps: Keep at most this many grasps (None = all).
    """

    threshold: float = 0.9
    sigma: float = 1.0
    front_band: float = 0.5
    interior_dilation: int = 2
    nms_window: int = 5
    min_width: float = 0.01
    max_width: float | None = 0.08
    max_grasps: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.threshold <= 1.0:
            raise ConfigError(f"DetectionConfig.threshold must be in [0, 1], got {self.threshold}")
        if not self.sigma >= 0:
            raise ConfigError(f"DetectionConfig.sigma must be >= 0 voxels, got {self.sigma}")
        if not -1.0 <= self.front_band <= 1.0:
            raise ConfigError(f"DetectionConfig.front_band must be in [-1, 1], got {self.front_band}")
        if int(self.interior_dilation) != self.interior_dilation or self.interior_dilation < 0:
            raise ConfigError("DetectionConfig.interior_dilation must be an int >= 0, got "
                              f"{self.interior_dilation}")
        if int(self.nms_window) != self.nms_window or self.nms_window < 1 or self.nms_window % 2 == 0:
            raise ConfigError(f"DetectionConfig.nms_window must be an odd int >= 1, got {self.nms_window}")
        if not 0 <= self.min_width <= (math.inf if self.max_width is None else self.max_width):
            raise ConfigError(f"DetectionConfig needs 0 <= min_width <= max_width, got "
                              f"{self.min_width}, {self.max_width}")
        if self.max_grasps is not None and (int(self.max_grasps) != self.max_grasps or self.max_grasps < 1):
            raise ConfigError(f"DetectionConfig.max_grasps must be None or an int >= 1, got "
                              f"{self.max_grasps}")


@functools.lru_cache(maxsize=8)
def _gaussian_matrix(sigma: float, n: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """``(n, n)`` matrix applying a 1-D Gaussian (radius 4 sigma) with replicated edges."""
    radius = int(4.0 * sigma + 0.5)
    t = np.arange(-radius, radius + 1)
    k = np.exp(-0.5 * (t / sigma) ** 2)
    k /= k.sum()
    S = np.zeros((n, n))
    for i in range(n):
        np.add.at(S[i], np.clip(i + t, 0, n - 1), k)
    # A normal tensor even when first asked for under inference mode: the cached matrix also
    # serves training, where autograd must save it.
    with torch.inference_mode(False):
        return torch.as_tensor(S, dtype=dtype, device=device)


def smooth_quality(quality: Tensor, sigma: float) -> Tensor:
    """Separable Gaussian blur of cubic ``(..., n, n, n)`` volumes with replicated edges (scipy's
    ``gaussian_filter(mode="nearest")`` on each), as three small matrix products."""
    if sigma == 0:
        return quality
    S = _gaussian_matrix(float(sigma), quality.shape[-1], quality.device, quality.dtype)
    v = torch.einsum("ai,...ijk->...ajk", S, quality)
    v = torch.einsum("bj,...ajk->...abk", S, v)
    return torch.einsum("ck,...abk->...abc", S, v)


def scored_quality(quality: Tensor, sigma: float, logit_offset: float) -> Tensor:
    """The quality detection thresholds: :func:`smooth_quality`'s, with ``logit_offset`` added to
    its logit (a checkpoint's ``Conventions.quality_logit_offset``). Training's loss is on the
    smoothed quality, so that is where a change of class prior applies exactly."""
    smoothed = smooth_quality(quality, sigma)
    return smoothed if logit_offset == 0 else torch.sigmoid(torch.logit(smoothed, eps=1e-6) + logit_offset)


def box_max(volume: Tensor, radius: int) -> Tensor:
    """Maximum over the ``(2r+1)^3`` cube around each voxel of a ``(D, H, W)`` volume (clipped
    at the edges).

    On CPU separable, each pass as ``2r`` element-wise maxima of shifted views: about twice as
    fast as sliding windows (``unfold``) and many times faster than ``max_pool3d``. On a GPU,
    where each of those ``12r`` small launches costs more than the work, one pooling kernel
    (:func:`pooled_box_max`, the same maxima).
    """
    if volume.is_cuda:
        return pooled_box_max(volume, radius)
    v = volume
    for dim in range(3):
        out = v.clone()
        n = v.shape[dim]
        for shift in range(1, min(radius, n - 1) + 1):
            upper, lower = out.narrow(dim, shift, n - shift), out.narrow(dim, 0, n - shift)
            torch.maximum(upper, v.narrow(dim, 0, n - shift), out=upper)
            torch.maximum(lower, v.narrow(dim, shift, n - shift), out=lower)
        v = out
    return v


def pooled_box_max(volume: Tensor, radius: int) -> Tensor:
    """:func:`box_max` as one ``max_pool3d`` (its padding never wins a maximum: clipped edges)."""
    return F.max_pool3d(volume[None, None], 2 * radius + 1, stride=1, padding=radius)[0, 0]


def surface_mask(values: Tensor, weights: Tensor, config: DetectionConfig,
                 conventions: Conventions = OURS) -> Tensor:
    """Boolean ``(40, 40, 40)`` mask of the voxels that may hold a grasp point (see the module
    docstring), by the checkpoint's ``conventions.mask`` rule."""
    if conventions.mask == "in_front_of_surface":
        return front_surface_mask(values, weights)
    observed = weights > 0
    keep = observed & (values <= config.front_band)
    behind = (observed & (values < 0)).float()
    interior = box_max(behind, config.interior_dilation) > 0
    return keep | (interior & ~observed)


def front_surface_mask(values: Tensor, weights: Tensor) -> Tensor:
    """VGN's mask: on its narrow-band grid, the voxels in front of a surface (grid > 0.5), dilated
    twice (6-connected) without entering the voxels behind one (0.001 < grid < 0.5)."""
    grid = tsdf_to_network_input(values, weights, "narrow_band")
    keep = grid > VGN_FRONT
    blocked = (grid > VGN_INSIDE) & (grid < VGN_FRONT)
    for _ in range(VGN_DILATION):
        grown = keep.clone()
        for dim in range(3):
            n = keep.shape[dim]
            grown.narrow(dim, 1, n - 1).logical_or_(keep.narrow(dim, 0, n - 1))
            grown.narrow(dim, 0, n - 1).logical_or_(keep.narrow(dim, 1, n - 1))
        keep = keep | (grown & ~blocked)
    return keep


def select_voxels(quality: Tensor, values: Tensor, weights: Tensor, config: DetectionConfig,
                  width_at: Callable[[Tensor], Tensor],
                  conventions: Conventions = OURS) -> tuple[Tensor, Tensor]:
    """Steps 1-4: ``(N, 3)`` voxel indices and their smoothed (:func:`scored_quality`) qualities, best first.

    ``width_at(idx)`` returns predicted widths in metres at ``(M, 3)`` voxels; it is called only
    for the voxels that pass the threshold, so callers can evaluate the width head sparsely.
    """
    return select_smoothed(scored_quality(quality.float(), config.sigma, conventions.quality_logit_offset),
                           surface_mask(values, weights, config, conventions), config, width_at)


def select_smoothed(smoothed: Tensor, surface: Tensor, config: DetectionConfig,
                    width_at: Callable[[Tensor], Tensor]) -> tuple[Tensor, Tensor]:
    """Steps 3-4 of :func:`select_voxels` on a quality already smoothed by :func:`smooth_quality`
    (left unchanged) and the :func:`surface_mask` ``surface`` of its TSDF."""
    q = torch.where(surface & (smoothed >= config.threshold), smoothed, 0.0)
    idx = torch.nonzero(q)
    if idx.shape[0]:
        at = (idx[:, 0], idx[:, 1], idx[:, 2])
        q[at] = torch.where(width_outside(width_at(idx), config), 0.0, q[at])  # no boolean indexing: it waits
    return ranked_maxima(q, config)


def width_outside(width: Tensor, config: DetectionConfig) -> Tensor:
    """Where a predicted width (metres) is outside ``[min_width, max_width]``."""
    outside = width < config.min_width
    if config.max_width is not None:
        outside |= width > config.max_width
    return outside


def nms_maxima(q: Tensor, config: DetectionConfig) -> Tensor:
    """Step 4's mask: the voxels of positive ``q`` that equal their neighbourhood's maximum."""
    return (q == box_max(q, config.nms_window // 2)) & (q > 0)


def ranked_maxima(q: Tensor, config: DetectionConfig, maxima: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """The :func:`nms_maxima` of ``q`` (or the given mask of them) as ``(N, 3)`` indices and their
    qualities, best first (ties in index order), at most ``max_grasps``."""
    idx = torch.nonzero(nms_maxima(q, config) if maxima is None else maxima)
    score = q[idx[:, 0], idx[:, 1], idx[:, 2]]
    order = torch.argsort(score, descending=True, stable=True)[: config.max_grasps]
    return idx[order], score[order]


def as_tensor(a, device: torch.device) -> Tensor:
    """``a`` (a tensor or an array) as a tensor on ``device``; numpy inputs are copied as float32,
    since the kernels hand out read-only views."""
    return (a if isinstance(a, Tensor) else torch.from_numpy(np.array(a, dtype=np.float32))).to(device)
