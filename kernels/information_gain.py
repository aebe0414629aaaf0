"""Rear-side information gain (paper eq. 2) for a batch of candidate views, in one Warp launch.

For view x, ``G_x`` counts the voxels that lie inside the target box and hold an observed
negative value: hidden voxels behind already-seen surfaces, which the view would reveal. Each
voxel counts once per view (unique voxels; eq. 2 as written sums over the rays, which was
measured to change nothing: docs/results/README.md). The exact rule, shared with
``kernels.reference``:

- **Rays.** One ray per pixel of the camera downsampled by ``downsample``
  (``Intrinsics.downsampled``), from the optical centre through the pixel centre. With
  ``clip_to_box`` only pixels inside the bounding rectangle of the projected corners of the box
  snapped outward to voxel faces are cast (``floor``/``ceil``, clamped to the image; the whole
  image if a corner is not in front of the camera). No ray outside that rectangle can reach a
  counted voxel, so clipping changes the cost, never the gain.
- **Traversal.** ``t`` is the distance along the ray from the optical centre. The segment
  ``t in [near, far]`` is clipped to the grid ``[0, N * voxel_size]^3`` and its voxels are
  visited exactly, in order (Amanatides-Woo 3D-DDA; ties step x before y before z).
- **Stopping and counting.** "Observed" means ``weight > 0`` and ``-band <= value < band``:
  with ``band = inf`` (ours) every fused voxel, with VGN's ``band = 0.98`` (the authors' code,
  which casts its rays through VGN's grid, where only the truncation band holds values) observed
  free space beyond the band reads as empty, like unknown space. Walking the voxels in order:
  if the voxel is observed negative and the previous voxel was observed with a value >= 0,
  the ray has hit a surface facing the view and stops there, without counting it; otherwise an
  observed-negative voxel inside the box is counted (marked). Unobserved voxels break the
  front/behind chain, so negatives entered from unobserved space (the shadow side) count.
- **Box.** A voxel is inside the box when its centre lies in ``[bbox_min, bbox_max]``. A ray
  stops early once it can no longer reach the box, which cannot change any count.

Uniqueness uses a per-view mark buffer over the box's voxels: the first ray to mark a voxel
(``atomic_add`` returning 0) adds one to its view's gain, so no reduction pass is needed. All
geometry is float64 without FMA contraction, so CPU and CUDA give identical counts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import warp as wp

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics
from nbv_mj.kernels import _checks
from nbv_mj.kernels._readback import Readback

wp.set_module_options({"enable_backward": False, "fuse_fp": False})

_SKIP_MARGIN = 1e-6  # of a voxel: widens the early ray-box rejection so it stays conservative


@wp.func
def _boundary_t(index: int, step: int, origin: wp.float64, direction: wp.float64, voxel_size: wp.float64):
    # Where the ray leaves voxel ``index`` through a face normal to this axis.
    if step == 0:
        return wp.float64(wp.inf)
    face = index
    if step > 0:
        face = index + 1
    return (wp.float64(face) * voxel_size - origin) / direction


@wp.func
def _delta_t(step: int, direction: wp.float64, voxel_size: wp.float64):
    # Distance along the ray between two faces normal to this axis.
    if step == 0:
        return wp.float64(wp.inf)
    return voxel_size / wp.abs(direction)


@wp.func
def _sign(x: wp.float64):
    if x > wp.float64(0.0):
        return 1
    if x < wp.float64(0.0):
        return -1
    return 0


@wp.func
def _cannot_reach(index: int, step: int, lo: int, hi: int):
    # True if, moving along ``step``, this axis never again enters [lo, hi].
    return (step >= 0 and index > hi) or (step <= 0 and index < lo)


_UNOBSERVED = wp.constant(wp.uint8(0))
_FRONT = wp.constant(wp.uint8(1))  # observed, value >= 0
_BEHIND = wp.constant(wp.uint8(2))  # observed, value < 0


@wp.kernel
def _classify(
    # In:
    values_in: wp.array[wp.float32],
    weights_in: wp.array[wp.float32],
    band: wp.float32,
    # Out:
    state_out: wp.array[wp.uint8],
):
    # One byte per voxel for the marcher instead of a (value, weight) pair of floats. Flat
    # arrays: a 1-D launch is cheaper on the CPU backend than a 3-D one.
    i = wp.tid()
    state = _UNOBSERVED
    value = values_in[i]
    if weights_in[i] > 0.0 and value >= -band and value < band:
        state = _FRONT
        if value < 0.0:
            state = _BEHIND
    state_out[i] = state


@wp.func
def _state_at(
    # In:
    use_state: int,
    state_in: wp.array3d[wp.uint8],
    values_in: wp.array3d[wp.float32],
    weights_in: wp.array3d[wp.float32],
    band: wp.float32,
    i: int,
    j: int,
    k: int,
):
    if use_state != 0:
        return state_in[i, j, k]
    state = _UNOBSERVED
    value = values_in[i, j, k]
    if weights_in[i, j, k] > 0.0 and value >= -band and value < band:
        state = _FRONT
        if value < 0.0:
            state = _BEHIND
    return state


@wp.kernel
def _rear_side_gain(
    # In:
    use_state: int,  # 1: read state_in (from _classify), 0: classify values/weights on the fly
    state_in: wp.array3d[wp.uint8],
    values_in: wp.array3d[wp.float32],
    weights_in: wp.array3d[wp.float32],
    band: wp.float32,
    views_in: wp.array2d[wp.float64],  # (K, 12): rows of R_task_cam, then the optical centre
    rects_in: wp.array2d[wp.int32],  # (K, 4): u0, v0, width, height of the cast pixels
    rays_per_view: int,
    fx: wp.float64,
    fy: wp.float64,
    cx: wp.float64,
    cy: wp.float64,
    near: wp.float64,
    far: wp.float64,
    voxel_size: wp.float64,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    skip_min: wp.vec3d,
    skip_max: wp.vec3d,
    # Out:
    marks_out: wp.array[wp.int32],
    gains_out: wp.array[wp.int32],
):
    tid = wp.tid()
    view = tid // rays_per_view
    ray = tid - view * rays_per_view
    width = rects_in[view, 2]
    if ray >= width * rects_in[view, 3]:
        return
    u = rects_in[view, 0] + ray % width
    v = rects_in[view, 1] + ray // width

    one = wp.float64(1.0)
    rx = (wp.float64(u) - cx) / fx
    ry = (wp.float64(v) - cy) / fy
    norm = wp.sqrt(rx * rx + ry * ry + one)
    rz = one / norm
    rx = rx * rz
    ry = ry * rz
    V = views_in
    d = wp.vec3d(V[view, 0] * rx + V[view, 1] * ry + V[view, 2] * rz,
                 V[view, 3] * rx + V[view, 4] * ry + V[view, 5] * rz,
                 V[view, 6] * rx + V[view, 7] * ry + V[view, 8] * rz)
    o = wp.vec3d(V[view, 9], V[view, 10], V[view, 11])

    # Cheap rejection first: most rays of an unclipped view miss the (slightly widened) box.
    s0 = near
    s1 = far
    for a in range(3):
        if d[a] != wp.float64(0.0):
            inv = one / d[a]
            sa = (skip_min[a] - o[a]) * inv
            sb = (skip_max[a] - o[a]) * inv
            s0 = wp.max(s0, wp.min(sa, sb))
            s1 = wp.min(s1, wp.max(sa, sb))
        elif o[a] < skip_min[a] or o[a] > skip_max[a]:
            return
    if s0 > s1:
        return

    # The exact segment: [near, far] clipped to the grid's slabs.
    shape = wp.vec3i(values_in.shape[0], values_in.shape[1], values_in.shape[2])
    t0 = near
    t1 = far
    for a in range(3):
        if d[a] != wp.float64(0.0):
            ta = (wp.float64(0.0) - o[a]) / d[a]
            tb = (wp.float64(shape[a]) * voxel_size - o[a]) / d[a]
            t0 = wp.max(t0, wp.min(ta, tb))
            t1 = wp.min(t1, wp.max(ta, tb))
        elif o[a] < wp.float64(0.0) or o[a] > wp.float64(shape[a]) * voxel_size:
            return
    if t0 > t1:
        return

    # Start voxel, step signs and face-crossing distances, per axis as scalars (registers on GPU).
    nx = shape[0]
    ny = shape[1]
    nz = shape[2]
    ix = wp.clamp(wp.int32(wp.floor((o[0] + t0 * d[0]) / voxel_size)), 0, nx - 1)
    iy = wp.clamp(wp.int32(wp.floor((o[1] + t0 * d[1]) / voxel_size)), 0, ny - 1)
    iz = wp.clamp(wp.int32(wp.floor((o[2] + t0 * d[2]) / voxel_size)), 0, nz - 1)
    sx = _sign(d[0])
    sy = _sign(d[1])
    sz = _sign(d[2])
    if (_cannot_reach(ix, sx, box_lo[0], box_hi[0]) or _cannot_reach(iy, sy, box_lo[1], box_hi[1])
            or _cannot_reach(iz, sz, box_lo[2], box_hi[2])):
        return
    tx = _boundary_t(ix, sx, o[0], d[0], voxel_size)
    ty = _boundary_t(iy, sy, o[1], d[1], voxel_size)
    tz = _boundary_t(iz, sz, o[2], d[2], voxel_size)
    dtx = _delta_t(sx, d[0], voxel_size)
    dty = _delta_t(sy, d[1], voxel_size)
    dtz = _delta_t(sz, d[2], voxel_size)

    bny = box_hi[1] - box_lo[1] + 1
    bnz = box_hi[2] - box_lo[2] + 1
    view_base = view * (box_hi[0] - box_lo[0] + 1) * bny * bnz
    previous_front = bool(False)  # dynamic: it changes inside the loop
    while True:
        state = _state_at(use_state, state_in, values_in, weights_in, band, ix, iy, iz)
        if state == _BEHIND:
            if previous_front:
                break  # observed front -> observed negative: the ray hits a surface
            if (ix >= box_lo[0] and ix <= box_hi[0] and iy >= box_lo[1] and iy <= box_hi[1]
                    and iz >= box_lo[2] and iz <= box_hi[2]):
                slot = view_base + ((ix - box_lo[0]) * bny + (iy - box_lo[1])) * bnz + (iz - box_lo[2])
                if marks_out[slot] == 0:  # plain read first: most revisits skip the atomic
                    if wp.atomic_add(marks_out, slot, 1) == 0:
                        wp.atomic_add(gains_out, view, 1)
        previous_front = state == _FRONT

        # Step across the nearest face (ties: x, then y, then z); stop at the segment end, the
        # grid boundary, or once the box is out of reach along the stepped axis.
        if tx <= ty and tx <= tz:
            if tx >= t1:
                break
            ix += sx
            if ix < 0 or ix >= nx or _cannot_reach(ix, sx, box_lo[0], box_hi[0]):
                break
            tx = tx + dtx
        elif ty <= tz:
            if ty >= t1:
                break
            iy += sy
            if iy < 0 or iy >= ny or _cannot_reach(iy, sy, box_lo[1], box_hi[1]):
                break
            ty = ty + dty
        else:
            if tz >= t1:
                break
            iz += sz
            if iz < 0 or iz >= nz or _cannot_reach(iz, sz, box_lo[2], box_hi[2]):
                break
            tz = tz + dtz


def box_voxel_range(bbox_min: npt.ArrayLike, bbox_max: npt.ArrayLike, voxel_size: float,
                    shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Validate the box and return the inclusive index range ``(lo, hi)`` of voxels whose centre is in it."""
    bmin = np.asarray(bbox_min, dtype=np.float64)
    bmax = np.asarray(bbox_max, dtype=np.float64)
    if bmin.shape != (3,) or bmax.shape != (3,):
        raise InputError(f"bbox_min and bbox_max must be 3-vectors, got shapes {bmin.shape} and {bmax.shape}")
    if not (np.isfinite(bmin).all() and np.isfinite(bmax).all()):
        raise InputError("bbox_min/bbox_max contain NaN or inf; pass a finite task-frame box")
    if (bmax < bmin).any():
        raise InputError(f"box is inverted: bbox_max {bmax.tolist()} < bbox_min {bmin.tolist()} on some axis")
    if (bmax == bmin).any():
        raise InputError(f"box is empty: bbox_min == bbox_max on some axis ({bmin.tolist()})")
    extent = np.asarray(shape) * voxel_size
    if (bmax <= 0).any() or (bmin >= extent).any():
        raise InputError(f"box [{bmin.tolist()}, {bmax.tolist()}] lies entirely outside the volume "
                         f"[0, {extent.tolist()}] (task frame, metres); check its frame")
    # Compared with the centres as the TSDF convention computes them, (index + 0.5) * voxel_size:
    # dividing the edges by the voxel size instead can lose a centre that lies on an edge.
    lo, hi = np.empty(3, dtype=np.int64), np.empty(3, dtype=np.int64)
    for a in range(3):
        centres = (np.arange(shape[a]) + 0.5) * voxel_size
        lo[a] = np.searchsorted(centres, bmin[a], side="left")
        hi[a] = np.searchsorted(centres, bmax[a], side="right") - 1
    if (lo > hi).any():
        raise InputError(f"box [{bmin.tolist()}, {bmax.tolist()}] contains no voxel centre; enlarge it "
                         f"to at least one voxel ({voxel_size} m)")
    return lo, hi


def voxel_box(lo: np.ndarray, hi: np.ndarray, voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """The box covered by the cells of voxels ``lo..hi`` (the target box snapped out to voxel faces)."""
    return lo * voxel_size, (hi + 1) * voxel_size


def box_pixel_rects(T_task_cams: np.ndarray, camera: Intrinsics, box_min: np.ndarray, box_max: np.ndarray,
                    clip_to_box: bool = True) -> np.ndarray:
    """Per view ``(u0, v0, width, height)`` of the pixels whose rays can meet the box, as (K, 4) int32.

    The rectangle bounds the projected corners (``floor``/``ceil``, clamped to the image); it is
    the whole image when a corner is not in front of the camera or ``clip_to_box`` is off.
    """
    K = len(T_task_cams)
    full = np.array([0, 0, camera.width, camera.height])
    if not clip_to_box:
        return np.tile(full, (K, 1)).astype(np.int32)
    corners = np.array([[(box_min, box_max)[b >> a & 1][a] for a in range(3)] for b in range(8)])
    R = T_task_cams[:, :3, :3]
    p = np.einsum("kji,kcj->kci", R, corners[None] - T_task_cams[:, None, :3, 3])  # (K, 8, 3) camera frame
    z = p[..., 2]
    in_front = (z > 1e-9).all(axis=1)
    z = np.where(in_front[:, None], z, 1.0)
    u = camera.fx * p[..., 0] / z + camera.cx
    v = camera.fy * p[..., 1] / z + camera.cy
    u0 = np.maximum(np.floor(u.min(axis=1)), 0)
    v0 = np.maximum(np.floor(v.min(axis=1)), 0)
    u1 = np.minimum(np.ceil(u.max(axis=1)), camera.width - 1)
    v1 = np.minimum(np.ceil(v.max(axis=1)), camera.height - 1)
    width, height = np.maximum(u1 - u0 + 1, 0), np.maximum(v1 - v0 + 1, 0)
    empty = (width == 0) | (height == 0)
    rects = np.stack([u0, v0, np.where(empty, 0, width), np.where(empty, 0, height)], axis=1)
    return np.where(in_front[:, None], rects, full).astype(np.int32)


class RearSideGain:
    """Rear-side gain on one device, with buffers kept and reused across calls.

    Args:
        device: Warp device for the launch; ``None`` takes the device of the Warp arrays passed
            in (CPU for numpy input).
    """

    # A one-byte state grid (_classify) pays off once the rays read many voxels per voxel of the
    # grid; with fewer rays (the paper's 64x48 on CPU) the marcher classifies on the fly instead.
    # The estimate of reads is rays * max(grid shape); the two paths give identical results.
    state_threshold = 8.0

    def __init__(self, device: Any = None) -> None:
        self.device = None if device is None else _checks.device_of(device, {})
        self._key: tuple | None = None
        self._box_key: tuple | None = None
        self._poses_key: tuple | None = None  # the last valid poses, as raw bytes
        self._views_key: tuple | None = None  # what the device's view and rectangle tables hold

    def _allocate(self, device: wp.context.Device, K: int, box_n: np.ndarray, grid: tuple[int, ...]) -> None:
        # One set of buffers per (device, K, box size, grid): the policy keeps them all fixed.
        key = (str(device), K, tuple(box_n.tolist()), grid)
        if key == self._key:
            return
        self._views_key = None  # new tables: written on this call
        self._views = wp.empty((K, 12), dtype=wp.float64, device=device)
        self._rects = wp.empty((K, 4), dtype=wp.int32, device=device)
        self._marks = wp.empty(K * int(np.prod(box_n)), dtype=wp.int32, device=device)
        self._gains = wp.empty(K, dtype=wp.int32, device=device)
        self._read_gains = Readback(self._gains)
        self._state = wp.empty(grid, dtype=wp.uint8, device=device)
        self._state_flat = self._state.flatten()
        # numpy views of CPU buffers are written in place: no allocation or copy call per launch
        self._host_views = self._views.numpy() if device.is_cpu else None
        self._host_rects = self._rects.numpy() if device.is_cpu else None
        self._key = key

    def _box(self, bbox_min: npt.ArrayLike, bbox_max: npt.ArrayLike, voxel_size: float, shape: tuple[int, ...]):
        # The box is fixed for a whole episode: validate and convert it once.
        key = (np.asarray(bbox_min, dtype=np.float64).tobytes(), np.asarray(bbox_max, dtype=np.float64).tobytes(),
               float(voxel_size), shape)
        if key != self._box_key:
            lo, hi = box_voxel_range(bbox_min, bbox_max, voxel_size, shape)
            cell_lo, cell_hi = voxel_box(lo, hi, voxel_size)
            margin = _SKIP_MARGIN * voxel_size
            launch_args = [wp.vec3i(*lo.tolist()), wp.vec3i(*hi.tolist()),
                           wp.vec3d(*(cell_lo - margin)), wp.vec3d(*(cell_hi + margin))]
            self._box_args = (lo, hi, cell_lo, cell_hi, launch_args)
            self._box_key = key
        return self._box_args

    def _poses(self, T_task_cams: npt.ArrayLike) -> np.ndarray:
        # A policy passes the same candidate views at every update of an episode: validate
        # each distinct stack once.
        Ts = np.asarray(T_task_cams, dtype=np.float64)
        key = (Ts.shape, Ts.tobytes())
        if key != self._poses_key:
            Ts = _checks.rigid_poses(Ts, "T_task_cams")
            self._poses_key = key
        return Ts

    def _write_views(self, Ts: np.ndarray, camera: Intrinsics, cell_lo: np.ndarray, cell_hi: np.ndarray,
                     clip_to_box: bool, device: wp.context.Device) -> np.ndarray:
        """Fill the view and rectangle tables for ``Ts``, unless they hold them already (the
        same views, camera and box as the last call: no projection, no upload); the rectangles'
        areas, i.e. rays per view."""
        key = (self._poses_key, camera, self._box_key, clip_to_box)
        if key != self._views_key:
            K = len(Ts)
            rects = box_pixel_rects(Ts, camera, cell_lo, cell_hi, clip_to_box)
            host_views = np.concatenate([Ts[:, :3, :3].reshape(K, 9), Ts[:, :3, 3]], axis=1)
            if device.is_cpu:
                self._host_views[:] = host_views
                self._host_rects[:] = rects
            else:
                self._views.assign(host_views)
                self._rects.assign(rects)
            self._areas = rects[:, 2] * rects[:, 3]
            self._views_key = key
        return self._areas

    def __call__(self, values: Any, weights: Any, voxel_size: float, T_task_cams: npt.ArrayLike,
                 intrinsics: Intrinsics, downsample: float, bbox_min: npt.ArrayLike, bbox_max: npt.ArrayLike,
                 ray_range: tuple[float, float] | None = None, return_masks: bool = False,
                 clip_to_box: bool = True, band: float = np.inf) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """See :func:`rear_side_gain`."""
        device = _checks.device_of(self.device, {"values": values, "weights": weights})
        values_wp = _checks.grid_array(values, "values", device)
        weights_wp = _checks.grid_array(weights, "weights", device, values_wp.shape)
        if not (np.isfinite(voxel_size) and voxel_size > 0):
            raise InputError(f"voxel_size must be a positive length in metres, got {voxel_size}")
        Ts = self._poses(T_task_cams)
        if not isinstance(intrinsics, Intrinsics):
            raise InputError(f"intrinsics must be nbv_mj.geometry.Intrinsics, got {type(intrinsics).__name__}")
        camera = intrinsics.downsampled(downsample)
        near, far = check_ray_range(intrinsics, ray_range)
        if not band > 0:
            raise InputError(f"band must be > 0 (inf: every observed voxel), got {band}")
        shape = tuple(values_wp.shape)
        lo, hi, cell_lo, cell_hi, box_args = self._box(bbox_min, bbox_max, voxel_size, shape)
        K = len(Ts)
        box_n = hi - lo + 1
        self._allocate(device, K, box_n, shape)
        areas = self._write_views(Ts, camera, cell_lo, cell_hi, clip_to_box, device)
        marks, gains = self._marks, self._gains
        marks.zero_()
        gains.zero_()
        rays_per_view = int(areas.max())
        if rays_per_view > 0:
            use_state = int(areas.sum()) * max(shape) >= self.state_threshold * self._state.size
            if use_state:
                wp.launch(_classify, dim=self._state.size, device=device,
                          inputs=[values_wp.flatten(), weights_wp.flatten(), float(band)],
                          outputs=[self._state_flat])
            wp.launch(_rear_side_gain, dim=K * rays_per_view, device=device,
                      inputs=[int(use_state), self._state, values_wp, weights_wp, float(band), self._views,
                              self._rects,
                              rays_per_view, camera.fx, camera.fy, camera.cx, camera.cy, near, far,
                              float(voxel_size), *box_args],
                      outputs=[marks, gains])
        result = self._read_gains().astype(np.int64)
        if not return_masks:
            return result
        masks = np.zeros((K, *shape), dtype=bool)
        masks[:, lo[0]:hi[0] + 1, lo[1]:hi[1] + 1, lo[2]:hi[2] + 1] = marks.numpy().reshape(K, *box_n) > 0
        return result, masks


def check_ray_range(intrinsics: Intrinsics, ray_range: tuple[float, float] | None) -> tuple[float, float]:
    """The validated ``(near, far)`` ray range; ``None`` means the intrinsics' clipping planes."""
    if ray_range is None:
        return float(intrinsics.near), float(intrinsics.far)
    try:
        near, far = (float(x) for x in ray_range)
    except (TypeError, ValueError) as exc:
        raise InputError(f"ray_range must be a pair (near, far) in metres, got {ray_range!r}") from exc
    if not (np.isfinite(near) and np.isfinite(far) and 0 <= near < far):
        raise InputError(f"ray_range needs finite 0 <= near < far, got ({near}, {far})")
    return near, far


_workspaces: dict[str, RearSideGain] = {}


def rear_side_gain(values: Any, weights: Any, voxel_size: float, T_task_cams: npt.ArrayLike,
                   intrinsics: Intrinsics, downsample: float, bbox_min: npt.ArrayLike, bbox_max: npt.ArrayLike,
                   ray_range: tuple[float, float] | None = None, return_masks: bool = False,
                   clip_to_box: bool = True, device: Any = None,
                   band: float = np.inf) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Rear-side information gain of K candidate views in one launch (rule: module docstring).

    Args:
        values: (Nx, Ny, Nz) TSDF values (numpy, or a float32 Warp array for zero copy).
        weights: Matching weights; 0 means unobserved.
        voxel_size: Voxel edge in metres; the grid's origin is the task frame's origin.
        T_task_cams: (K, 4, 4) camera poses (optical frame) in the task frame, K >= 1.
        intrinsics: The full-resolution camera.
        downsample: Ray grid factor >= 1 (paper: 10, i.e. 64x48 rays for 640x480).
        bbox_min: Target box min corner, task frame, metres.
        bbox_max: Target box max corner.
        ray_range: ``(near, far)`` distances along each ray; default the intrinsics' planes.
        return_masks: Also return the (K, Nx, Ny, Nz) bool masks of the counted voxels.
        clip_to_box: Cast only pixels that can see the box (never changes the result).
        device: Launch device; default the Warp arrays' device, else CPU. Buffers are cached
            per device and reused between calls.
        band: Voxels with ``|value| >= band`` (``value < -band`` or ``value >= band``) read as
            unobserved; ``inf`` (default) keeps every fused voxel, 0.98 reads the grid as the
            authors' code does (module docstring).

    Returns:
        (K,) int64 gains, or ``(gains, masks)`` with ``return_masks``.
    """
    dev = _checks.device_of(device, {"values": values, "weights": weights})
    workspace = _workspaces.get(str(dev))
    if workspace is None:
        workspace = _workspaces[str(dev)] = RearSideGain(dev)
    return workspace(values, weights, voxel_size, T_task_cams, intrinsics, downsample, bbox_min, bbox_max,
                     ray_range, return_masks, clip_to_box, band)
