"""VGN's 3D fully convolutional grasp network, and an exact faster rewrite for inference.

Conventions (shared by training, checkpoints and detection):

* **Input.** A 40^3 TSDF in the kernels' convention (``values`` in [-1, 1], positive in free
  space, ``weights == 0`` unobserved) is mapped by :func:`tsdf_to_network_input` to one channel
  in [0, 1], by one of two mappings (a network is trained for one; its checkpoint records it):
  ``"observed"``: an observed voxel becomes ``0.5 * (value + 1)`` (0.5 on the surface, 1 in
  observed free space), an unobserved voxel 0; ``"narrow_band"`` (VGN's own grid): only
  observed voxels inside the truncation band (``-0.98 <= value < 0.98``) carry
  ``0.5 * (value + 1)``, free and unknown space alike are 0.
* **Outputs**, per voxel of the 40^3 grid: quality in [0, 1] (sigmoid), orientation as a unit
  quaternion in **(x, y, z, w)** order (scipy's) of ``R_task_tcp``, and width in **voxel units**
  (multiply by the voxel size for metres). Voxel units keep the network scale-free: it only
  ever sees voxels, since the TSDF values are normalised by a truncation given in voxels.
* The TCP is the point between the fingertips, z = approach, x = closing direction.
"""

from __future__ import annotations

import math

from typing import Literal, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from nbv_mj.errors import InputError
from nbv_mj.workspace import GRID_SIZE, WORKSPACE

DEFAULT_VOXEL_SIZE = WORKSPACE.size / GRID_SIZE
QUATERNION_ORDER = "xyzw"

InputMapping = Literal["observed", "narrow_band"]
# How each mapping is spelled in a checkpoint's architecture record.
INPUT_MAPPINGS: dict[str, str] = {
    "observed": "observed: 0.5*(value+1); unobserved: 0",
    "narrow_band": "observed and -0.98 <= value < 0.98: 0.5*(value+1); else 0",
}
NARROW_BAND = 0.98  # |value| bound of VGN's band (its grid keeps -0.98 <= tsdf < 0.98)

# Everything a checkpoint must agree on to be loadable by this code; ``input_mapping`` is the
# default network's and may be any of INPUT_MAPPINGS' values (see ``architecture``).
ARCHITECTURE: dict = {
    "name": "vgn-fcn",
    "grid_size": GRID_SIZE,
    "encoder": [[1, 16, 5], [16, 32, 3], [32, 64, 3]],  # [in, out, kernel], stride 2
    "decoder": [[64, 64, 3], [64, 32, 3], [32, 16, 5]],  # each followed by a 2x upsample
    "upsample": "nearest",
    "head_kernel": 5,
    "heads": {"quality": 1, "rotation": 4, "width": 1},
    "quaternion_order": QUATERNION_ORDER,
    "width_unit": "voxel",
    "input_mapping": INPUT_MAPPINGS["observed"],
}


def architecture(mapping: InputMapping) -> dict:
    """The architecture record of a network trained on ``mapping``'s input."""
    return {**ARCHITECTURE, "input_mapping": INPUT_MAPPINGS[mapping]}


def check_input_mapping(mapping: str) -> InputMapping:
    """``mapping`` if it names an input mapping, else :class:`InputError` listing them."""
    if mapping not in INPUT_MAPPINGS:
        raise InputError(f"input mapping {mapping!r} is unknown; use one of {', '.join(INPUT_MAPPINGS)}")
    return mapping  # type: ignore[return-value]

_HEAD_NAMES = ("quality", "rotation", "width")


class VGNOutput(NamedTuple):
    """Per-voxel network outputs (leading batch dimension in torch, none in numpy results).

    Attributes:
        quality: ``(40, 40, 40)`` grasp success probability.
        rotation: ``(4, 40, 40, 40)`` unit quaternion (x, y, z, w) of the TCP in the task frame.
        width: ``(40, 40, 40)`` opening width (voxel units from the network; metres from
            :meth:`nbv_mj.grasping.detection.VGN.predict`).
    """

    quality: Tensor | np.ndarray
    rotation: Tensor | np.ndarray
    width: Tensor | np.ndarray


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"`` picks CUDA when available; ``"cpu"``/``"cuda[:n]"`` are checked for availability."""
    if isinstance(device, torch.device):
        dev = device
    elif device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    else:
        try:
            dev = torch.device(device)
        except (RuntimeError, TypeError) as exc:
            raise InputError(f"device {device!r} is not a torch device; use 'auto', 'cpu' or 'cuda'") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device {device!r} requested but CUDA is not available; use 'cpu' or 'auto'")
    if dev.type not in ("cpu", "cuda"):
        raise InputError(f"device {device!r} is not supported; use 'auto', 'cpu' or 'cuda'")
    return dev


def check_tsdf(values, weights, name: str = "tsdf") -> None:
    """Raise :class:`InputError` unless ``values``/``weights`` are a valid 40^3 TSDF.

    Accepts numpy arrays or torch tensors (any device). Requires floating dtypes, the
    ``(40, 40, 40)`` shape, finite entries, values in [-1, 1] and non-negative weights.
    """
    check_tsdf_layout(values, weights, name)
    check_tsdf_statistics(*_tsdf_statistics(values, weights), name=name)


def check_tsdf_layout(values, weights, name: str = "tsdf") -> None:
    """The part of :func:`check_tsdf` that reads no values: types, shapes and dtypes."""
    expected = (GRID_SIZE,) * 3
    for label, arr in (("values", values), ("weights", weights)):
        if not isinstance(arr, (np.ndarray, Tensor)):
            raise InputError(f"{name} {label} must be a numpy array or torch tensor, got "
                             f"{type(arr).__name__}")
        if tuple(arr.shape) != expected:
            raise InputError(f"{name} {label} must have shape {expected} (VGN's grid), got "
                             f"{tuple(arr.shape)}; integrate the TSDF with 40 voxels per side")
        if isinstance(arr, Tensor):
            floating = arr.dtype.is_floating_point
        else:
            floating = np.issubdtype(arr.dtype, np.floating)
        if not floating:
            raise InputError(f"{name} {label} has dtype {arr.dtype}; pass float32 (the kernels' TSDF output)")


def check_tsdf_statistics(values_finite: bool, weights_finite: bool, lo: float, hi: float, weight_min: float,
                          name: str = "tsdf") -> None:
    """The part of :func:`check_tsdf` that reads values, from their statistics."""
    if not values_finite:
        raise InputError(f"{name} values contain NaN or inf; the kernels store 0 for unobserved voxels, "
                         "so check the fusion inputs (depth, poses)")
    if not weights_finite:
        raise InputError(f"{name} weights contain NaN or inf; pass the kernels' integration weights")
    if lo < -1.001 or hi > 1.001:
        raise InputError(f"{name} values span [{lo:.3g}, {hi:.3g}] but "
                         "must lie in [-1, 1] (signed distance / truncation); normalise by the truncation")
    if weight_min < 0:
        raise InputError(f"{name} weights must be >= 0 (0 = unobserved), got min {weight_min:.3g}")


def tsdf_extrema(values: Tensor, weights: Tensor) -> Tensor:
    """``(4,)`` float64: the values' and the weights' minimum and maximum, on the values' device.

    They alone tell finiteness (a NaN propagates into both, an infinity is one of them), so on a
    GPU the checks take four reductions and one copy to the host instead of five synchronisations.
    """
    extrema = [*torch.aminmax(values), *(x.to(values.device) for x in torch.aminmax(weights))]
    return torch.stack([x.double() for x in extrema])


def statistics_from_extrema(lo: float, hi: float, weight_lo: float, weight_hi: float) -> tuple[bool, bool, float,
                                                                                              float, float]:
    """:func:`check_tsdf_statistics`'s arguments from :func:`tsdf_extrema`'s four numbers."""
    return (math.isfinite(lo) and math.isfinite(hi), math.isfinite(weight_lo) and math.isfinite(weight_hi), lo, hi,
            weight_lo)


def _tsdf_statistics(values, weights) -> tuple[bool, bool, float, float, float]:
    """Whether values and weights are finite, the values' range and the smallest weight."""
    if all(isinstance(a, Tensor) and a.device.type != "cpu" for a in (values, weights)):
        return statistics_from_extrema(*tsdf_extrema(values, weights).tolist())
    # numpy (CPU tensors through zero-copy views): its finiteness test is ~50x faster than torch's there
    values, weights = (a.detach().cpu().numpy() if isinstance(a, Tensor) else np.asarray(a) for a in (values, weights))
    return (bool(np.isfinite(values).all()), bool(np.isfinite(weights).all()), float(values.min()),
            float(values.max()), float(weights.min()))


def tsdf_to_network_input(values, weights, mapping: InputMapping = "observed"):
    """Map a TSDF in the kernels' convention to VGN's one-channel [0, 1] grid (same type as input).

    ``"observed"``: observed voxels (``weights > 0``) become ``0.5 * (value + 1)``, unobserved
    ones 0. ``"narrow_band"``: only observed voxels with ``-0.98 <= value < 0.98`` carry
    ``0.5 * (value + 1)``; the rest is 0. Works on numpy arrays and torch tensors of any shape;
    no validation (see :func:`check_tsdf`).
    """
    if isinstance(values, Tensor):
        values = values.float()
        keep = weights > 0
        if mapping == "narrow_band":
            keep = keep & (values >= -NARROW_BAND) & (values < NARROW_BAND)
        return torch.where(keep, 0.5 * (values + 1.0), torch.zeros((), device=values.device))
    values = np.asarray(values, dtype=np.float32)
    keep = np.asarray(weights) > 0
    if mapping == "narrow_band":
        keep &= (values >= -NARROW_BAND) & (values < NARROW_BAND)
    return np.where(keep, 0.5 * (values + 1.0), np.float32(0.0)).astype(np.float32)


def _conv(c_in: int, c_out: int, k: int, stride: int = 1) -> nn.Conv3d:
    return nn.Conv3d(c_in, c_out, k, stride=stride, padding=k // 2)


class VGNNet(nn.Module):
    """VGN's FCN: a 3-level strided encoder, a decoder with nearest 2x upsampling, three heads.

    313,238 parameters. ``forward`` takes ``(B, 1, 40, 40, 40)`` network inputs (see
    :func:`tsdf_to_network_input`) and returns a :class:`VGNOutput` of batched tensors.
    ``input_mapping`` names the input the network is (to be) trained on; it is no parameter,
    but it travels with the network into its checkpoint and into detection.
    """

    def __init__(self, input_mapping: InputMapping = "observed") -> None:
        super().__init__()
        self.input_mapping = check_input_mapping(input_mapping)
        self.encoder = nn.ModuleList(_conv(i, o, k, stride=2) for i, o, k in ARCHITECTURE["encoder"])
        self.decoder = nn.ModuleList(_conv(i, o, k) for i, o, k in ARCHITECTURE["decoder"])
        k, c = ARCHITECTURE["head_kernel"], ARCHITECTURE["decoder"][-1][1]
        self.heads = nn.ModuleDict({n: _conv(c, o, k) for n, o in ARCHITECTURE["heads"].items()})

    def trunk(self, x: Tensor) -> Tensor:
        """Shared features at full resolution, ``(B, 16, 40, 40, 40)``."""
        for conv in self.encoder:
            x = F.relu(conv(x))
        for conv in self.decoder:
            x = F.interpolate(F.relu(conv(x)), scale_factor=2, mode="nearest")
        return x

    def head_logits(self, features: Tensor) -> Tensor:
        """Raw dense head outputs, ``(B, 6, 40, 40, 40)``: quality logit, quaternion, width."""
        return torch.cat([self.heads[n](features) for n in _HEAD_NAMES], dim=1)

    def forward(self, x: Tensor) -> VGNOutput:
        return split_heads(self.head_logits(self.trunk(x)), dim=1)


def split_heads(raw: Tensor, dim: int) -> VGNOutput:
    """Turn raw head outputs (6 entries along ``dim``) into quality, unit quaternion and width."""
    quality, rotation, width = torch.split(raw, [1, 4, 1], dim=dim)
    return VGNOutput(torch.sigmoid(quality).squeeze(dim), F.normalize(rotation, dim=dim), width.squeeze(dim))


# --- Exact fast rewrite for inference -------------------------------------------------------
#
# A kernel-5 conv after a nearest 2x upsample reads, for each output parity (even/odd index),
# only 3 distinct coarse voxels per axis. Summing the fine taps that hit the same coarse voxel
# turns it into a kernel-3 conv on the coarse grid with 8x the output channels, followed by a
# 3D pixel shuffle. A kernel-3 conv after the upsample reads 2 coarse voxels per parity, at
# offsets -1, 0 (even) and 0, +1 (odd): a kernel-2 conv on the coarse grid, whose outputs each
# parity reads from its own offset. For VGN this removes ~80% of the multiply-adds (decoder
# convs 2 and 3 and the heads).

# _FOLD5[p][t, u] = 1 when fine tap t (offset t-2) of an output with parity p reads coarse tap u
# (offset u-1): floor((2c + p + t - 2) / 2) - c + 1 = u.
_FOLD5 = torch.tensor([[[1 if (p + t - 2) // 2 + 1 == u else 0 for u in range(3)] for t in range(5)]
                       for p in range(2)], dtype=torch.float32)
# _FOLD3[p][t, u] = 1 when fine tap t (offset t-1) of parity p reads coarse tap u (offset p-1+u).
_FOLD3 = torch.tensor([[[1 if (p + t - 1) // 2 == p - 1 + u else 0 for u in range(2)] for t in range(3)]
                       for p in range(2)], dtype=torch.float32)


_FOLDS = {5: _FOLD5, 3: _FOLD3}


def fold_upsampled_conv(weight: Tensor, bias: Tensor) -> tuple[Tensor, Tensor]:
    """Coarse-grid weights equivalent to ``conv(upsample2x(x))`` for a kernel-5 or kernel-3 conv.

    Kernel 5 folds to kernel-3 weights ``(8*O, I, 3, 3, 3)``; kernel 3 folds to kernel-2
    weights ``(8*O, I, 2, 2, 2)``, whose padding-1 outputs are read with
    :func:`parity_windows`. Output channel ``p * O + o`` holds parity ``p = 4*pi + 2*pj + pk``;
    undo with :func:`pixel_shuffle3d`.
    """
    k = tuple(weight.shape[2:])
    if k not in ((5, 5, 5), (3, 3, 3)):
        raise InputError(f"fold_upsampled_conv needs a kernel-5 or kernel-3 conv, got kernel {k}")
    A = _FOLDS[k[0]].to(weight)
    folded = torch.einsum("oiabc,pax,qby,rcz->pqroixyz", weight, A, A, A)
    return folded.reshape(8 * weight.shape[0], *folded.shape[4:]), bias.repeat(8)


def parity_windows(y: Tensor) -> Tensor:
    """``(B, 8*C, n+1, m+1, l+1)`` outputs of a kernel-2 :func:`fold_upsampled_conv` conv to the
    ``(B, 8*C, n, m, l)`` that :func:`pixel_shuffle3d` takes: parity ``(pi, pj, pk)`` starts at
    offset ``(pi, pj, pk)``."""
    C = y.shape[1] // 8
    n, m, l = (size - 1 for size in y.shape[2:])

    def window(p: int) -> Tensor:
        i, j, k = p >> 2, p >> 1 & 1, p & 1
        return y[:, p * C:(p + 1) * C, i:i + n, j:j + m, k:k + l]

    return torch.cat([window(p) for p in range(8)], dim=1)


def fast_conv3d(x: Tensor, weight: Tensor, bias: Tensor | None, stride: int = 1, padding: int = 1) -> Tensor:
    """conv3d that always takes oneDNN on CPU: PyTorch's heuristic sends VGN's small batch-1
    kernel-3 convs to a slow im2col path that is 2-7x slower here."""
    if x.device.type == "cpu" and x.dtype == torch.float32 and torch.backends.mkldnn.is_available():
        return torch.ops.aten.mkldnn_convolution(x.contiguous(), weight, bias, [padding] * 3, [stride] * 3,
                                                 [1] * 3, 1)
    return F.conv3d(x, weight, bias, stride=stride, padding=padding)


def pixel_shuffle3d(x: Tensor) -> Tensor:
    """``(B, 8*C, n, n, n)`` parity-major channels to ``(B, C, 2n, 2n, 2n)``."""
    B, C8, n, m, l = x.shape
    C = C8 // 8
    x = x.view(B, 2, 2, 2, C, n, m, l).permute(0, 4, 5, 1, 6, 2, 7, 3)
    return x.reshape(B, C, 2 * n, 2 * m, 2 * l)


class FoldedVGN:
    """VGN with the upsample + kernel-5 convs folded: equal to :class:`VGNNet`, ~5x fewer MACs.

    A view of ``net``'s current weights (build a new one after they change). Built under
    autograd it is differentiable, so training uses it too. ``coarse_features`` returns the
    decoder's last features at 20^3 (before the final upsample); ``dense`` evaluates chosen
    heads on the whole 40^3 grid from them, and ``heads_at`` only at given 40^3 voxels, so
    training and post-processing pay for the heads only where they need them.
    """

    def __init__(self, net: VGNNet) -> None:
        self.encoder = net.encoder
        self.dec1 = net.decoder[0]
        self.w2, self.b2 = fold_upsampled_conv(net.decoder[1].weight, net.decoder[1].bias)
        self.w3, self.b3 = fold_upsampled_conv(net.decoder[2].weight, net.decoder[2].bias)
        self._heads = {n: fold_upsampled_conv(net.heads[n].weight, net.heads[n].bias) for n in _HEAD_NAMES}
        self._cache: dict[tuple[str, ...], tuple[Tensor, Tensor, int]] = {}
        self._offsets: dict[torch.device, Tensor] = {}

    def coarse_features(self, x: Tensor) -> Tensor:
        """``(B, 16, 20, 20, 20)`` features; upsampling them 2x gives :meth:`VGNNet.trunk`."""
        for conv in self.encoder:
            x = F.relu(fast_conv3d(x, conv.weight, conv.bias, stride=2, padding=conv.padding[0]))
        x = F.relu(fast_conv3d(x, self.dec1.weight, self.dec1.bias))
        # decoder convs 2 and 3 with the upsamples before them folded in
        x = F.relu(pixel_shuffle3d(parity_windows(fast_conv3d(x, self.w2, self.b2))))
        return F.relu(pixel_shuffle3d(fast_conv3d(x, self.w3, self.b3)))

    def _head_params(self, names: tuple[str, ...]) -> tuple[Tensor, Tensor, int]:
        if names not in self._cache:
            sizes = [ARCHITECTURE["heads"][n] for n in names]
            # Regroup to parity-major over the concatenated heads so one pixel shuffle serves all.
            w = torch.cat([self._heads[n][0].view(8, s, -1) for n, s in zip(names, sizes)], dim=1)
            b = torch.cat([self._heads[n][1].view(8, s) for n, s in zip(names, sizes)], dim=1)
            self._cache[names] = (w.view(8 * sum(sizes), -1, 3, 3, 3), b.flatten(), sum(sizes))
        return self._cache[names]

    def dense(self, coarse: Tensor, names: tuple[str, ...] = _HEAD_NAMES) -> Tensor:
        """Raw outputs of heads ``names`` (in that order) on the full grid, ``(B, K, 40, 40, 40)``."""
        w, b, _ = self._head_params(names)
        return pixel_shuffle3d(fast_conv3d(coarse, w, b))

    def heads_at(self, coarse: Tensor, index: Tensor, names: tuple[str, ...] = _HEAD_NAMES) -> Tensor:
        """Raw outputs ``(N, K)`` of heads ``names`` at fine voxels ``index`` = ``(N, 4)`` rows
        ``(b, i, j, k)``; equal to gathering :meth:`dense` there, at O(N) cost."""
        w, b, total = self._head_params(names)
        n = coarse.shape[-1]
        ijk = index[:, 1:]
        parity = (ijk[:, 0] % 2) * 4 + (ijk[:, 1] % 2) * 2 + ijk[:, 2] % 2
        # Grasps and candidates cluster, so fine voxels share coarse cells: gather each cell once.
        cell = ijk // 2
        key = ((index[:, 0] * n + cell[:, 0]) * n + cell[:, 1]) * n + cell[:, 2]
        cells, inverse = torch.unique(key, return_inverse=True)
        bc = torch.stack([cells // n**3, (cells // n**2) % n, (cells // n) % n, cells % n], dim=1)
        at = bc[:, None, 1:] + self._window_offsets(coarse.device)[None]  # (U, 27, 3) in padded coordinates
        fp = F.pad(coarse, (1,) * 6)
        patches = fp[bc[:, :1], :, at[..., 0], at[..., 1], at[..., 2]]  # (U, 27, C)
        patches = patches.transpose(1, 2).reshape(len(cells), coarse.shape[1] * 27)
        out = torch.addmm(b, patches, w.flatten(1).t()).view(-1, 8, total)
        return out[inverse, parity]

    def _window_offsets(self, device: torch.device) -> Tensor:
        """The ``(27, 3)`` offsets of a kernel-3 window, made once per device (a GPU pays a launch
        for each small op)."""
        if device not in self._offsets:
            with torch.inference_mode(False):  # a normal tensor: training indexes with it too
                d = torch.arange(3, device=device)
                self._offsets[device] = torch.stack(torch.meshgrid(d, d, d, indexing="ij"), dim=-1).reshape(-1, 3)
        return self._offsets[device]

    def __call__(self, x: Tensor) -> VGNOutput:
        return split_heads(self.dense(self.coarse_features(x)), dim=1)
