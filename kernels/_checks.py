"""Input validation for the kernel wrappers: cheap fast paths in front of the geometry helpers.

``nbv_mj.geometry.check_rigid_batch`` and ``check_depth`` are the authority on what is valid and
on the error messages, but they cost about 1.2 ms (16 poses) and 3 ms (640x480 depth) here,
which is most of the per-call budget of the kernels. The fast paths below accept only inputs
that the helpers certainly accept (their tests are at least as strict) and hand anything else
to the helpers, which then either accept it or raise the canonical ``InputError``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import warp as wp

from nbv_mj.errors import InputError
from nbv_mj.geometry import MILLIMETRE_MEDIAN, RIGID_TOLERANCE, Intrinsics, check_depth, check_rigid_batch
from nbv_mj.kernels._readback import Readback

wp.set_module_options({"enable_backward": False})

_COUNT_THREADS = wp.constant(16384)  # pixels per thread ~19 at 640x480: few atomics, coalesced reads


def rigid_poses(poses: npt.ArrayLike, name: str = "poses") -> np.ndarray:
    """Validate a (K, 4, 4) stack of rigid transforms (K >= 1) and return it as float64."""
    Ts = np.asarray(poses, dtype=np.float64)
    if Ts.ndim == 3 and Ts.shape[0] > 0 and Ts.shape[1:] == (4, 4) and np.isfinite(Ts).all():
        R = Ts[:, :3, :3]
        # Pure absolute tolerances: stricter than the helper's np.allclose (atol + rtol).
        orth = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max()
        det = np.abs(np.linalg.det(R) - 1.0).max()
        row = np.abs(Ts[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max()
        if orth <= RIGID_TOLERANCE and det <= RIGID_TOLERANCE and row <= RIGID_TOLERANCE:
            return Ts
    return check_rigid_batch(Ts, name)


def rigid_pose(pose: npt.ArrayLike, name: str = "pose") -> np.ndarray:
    """Validate one 4x4 rigid transform and return it as float64."""
    T = np.asarray(pose, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"{name} must be a 4x4 homogeneous transform, got shape {T.shape}")
    return rigid_poses(T[None], name)[0]


def depth_image(depth: npt.ArrayLike, intrinsics: Intrinsics, name: str = "depth") -> np.ndarray:
    """Validate a depth image in metres against ``intrinsics``; return it as float32."""
    d = np.asarray(depth)
    if d.ndim == 2 and d.dtype == np.float32 and d.shape == (intrinsics.height, intrinsics.width):
        with np.errstate(invalid="ignore"):
            negative = bool((d < 0).any())  # also true for -inf, which the helper allows
            valid = (d > 0) & (d < np.inf)
            n_valid = int(np.count_nonzero(valid))
            n_large = int(np.count_nonzero(valid & (d > MILLIMETRE_MEDIAN)))
        if _fast_path_accepts(negative, n_valid, n_large):
            return d
    return check_depth(d, intrinsics, name)


def _fast_path_accepts(negative: bool, n_valid: int, n_large: int) -> bool:
    # With at most n/2 - 1 large values both middle elements are small: median <= threshold.
    return not negative and (n_large == 0 or 2 * n_large <= n_valid - 2)


@wp.kernel
def _count_depth(
    depth: wp.array2d[wp.float32],
    large: wp.float32,
    counts: wp.array[wp.int32],  # out: negative (-inf too), valid (finite, > 0), valid and > large
):
    t = wp.tid()
    width = depth.shape[1]
    negative = int(0)
    valid = int(0)
    big = int(0)
    for n in range(t, depth.shape[0] * width, _COUNT_THREADS):
        d = depth[n // width, n % width]
        if d < wp.float32(0.0):
            negative += 1
        elif d > wp.float32(0.0) and d < wp.float32(wp.inf):
            valid += 1
            if d > large:
                big += 1
    if negative > 0:
        wp.atomic_add(counts, 0, negative)
    if valid > 0:
        wp.atomic_add(counts, 1, valid)
    if big > 0:
        wp.atomic_add(counts, 2, big)


class DepthUpload:
    """A reused device buffer for numpy depth images, value-checked on the device.

    On the H200's host (2026-12-24) a TSDF call with a numpy 640x480 depth took 0.76 ms, and
    0.13 ms with the depth already on the GPU: :func:`depth_image`'s numpy passes and the
    upload were the rest. Here a float32 image of the right shape is uploaded first and the same counts
    (negative, valid, large) are taken by one kernel, with one small copy back; an image they do
    not clear, or any other input, goes through :func:`depth_image` on the host, which accepts
    it or raises the canonical error. Nothing but this buffer is written before the verdict.
    """

    def __init__(self, device: wp.context.Device) -> None:
        self.device = device
        self._buffer: wp.array | None = None
        self._counts = wp.zeros(3, dtype=wp.int32, device=device)
        self._read_counts = Readback(self._counts)

    def __call__(self, depth: npt.ArrayLike, intrinsics: Intrinsics) -> wp.array:
        shape = (intrinsics.height, intrinsics.width)
        d = np.asarray(depth)
        if self._buffer is None or tuple(self._buffer.shape) != shape:
            self._buffer = wp.empty(shape, dtype=wp.float32, device=self.device)
        if not (d.ndim == 2 and d.dtype == np.float32 and d.shape == shape):
            self._buffer.assign(np.ascontiguousarray(depth_image(d, intrinsics)))
            return self._buffer
        self._buffer.assign(np.ascontiguousarray(d))
        self._counts.zero_()
        wp.launch(_count_depth, dim=int(_COUNT_THREADS), device=self.device,
                  inputs=[self._buffer, float(MILLIMETRE_MEDIAN)], outputs=[self._counts])
        negative, n_valid, n_large = (int(c) for c in self._read_counts())
        if not _fast_path_accepts(negative > 0, n_valid, n_large):
            depth_image(d, intrinsics)  # raises, or accepts an image only the full check clears
        return self._buffer


def device_of(device: Any, arrays: dict[str, Any]) -> wp.context.Device:
    """Resolve the launch device from ``device`` and the Warp arrays among ``arrays``.

    Warp arrays must all live on one device, and on ``device`` when that is given; numpy
    inputs are copied to the resolved device. ``device=None`` with no Warp array means CPU.
    """
    on = {name: a.device for name, a in arrays.items() if isinstance(a, wp.array)}
    if len({str(d) for d in on.values()}) > 1:
        listing = ", ".join(f"{n} on {d}" for n, d in on.items())
        raise InputError(f"mismatched array devices ({listing}); move them to one device")
    if device is None:
        return next(iter(on.values())) if on else wp.get_device("cpu")
    try:
        dev = wp.get_device(device)
    except (RuntimeError, ValueError) as exc:
        available = ", ".join(str(d) for d in wp.get_devices())
        raise InputError(f"device {device!r} is not available here (available: {available})") from exc
    for n, d in on.items():
        if str(d) != str(dev):
            raise InputError(f"mismatched array devices: {n} is on {d} but device={dev}; "
                             "pass arrays on the launch device or numpy arrays")
    return dev


def grid_array(a: Any, name: str, device: wp.context.Device, shape: tuple[int, ...] | None = None) -> wp.array:
    """A float32 3-D Warp array on ``device`` from a numpy or Warp array (no copy when possible)."""
    if isinstance(a, wp.array):
        if a.dtype != wp.float32 or a.ndim != 3:
            raise InputError(f"{name} must be a 3-D float32 Warp array, got {a.ndim}-D {a.dtype.__name__}")
        if not a.is_contiguous:
            raise InputError(f"{name} must be a contiguous Warp array; pass a.contiguous()")
        arr = a
    else:
        x = np.asarray(a)
        if x.ndim != 3:
            raise InputError(f"{name} must be a 3-D (Nx, Ny, Nz) grid, got shape {x.shape}")
        if not (np.issubdtype(x.dtype, np.floating) or np.issubdtype(x.dtype, np.integer)):
            raise InputError(f"{name} has dtype {x.dtype}; pass a float32 grid")
        x = np.ascontiguousarray(x, dtype=np.float32)
        arr = wp.array(x, dtype=wp.float32, device=device, copy=not device.is_cpu)
    if shape is not None and tuple(arr.shape) != tuple(shape):
        raise InputError(f"{name} has shape {tuple(arr.shape)} but must match {tuple(shape)}")
    return arr
