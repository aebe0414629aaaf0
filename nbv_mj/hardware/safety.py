"""Safety limits and checks for the real arm, as plain numpy so they are testable without one.

Every motion command passes through here before it reaches franky: camera twists are scaled
down to the speed limits and so that neither the camera nor the TCP leaves its workspace box
within the command's duration; joint waypoints must be finite and inside the joint limits. The
bbox and camera-resolution checks run before the first motion of a run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import yaml

from nbv_mj.errors import InputError
from nbv_mj.geometry import Box, Intrinsics
from nbv_mj.hardware.errors import UnsafeCommand
from nbv_mj.robot import panda
from nbv_mj.workspace import WORKSPACE


# Joint position limits [rad] from Franka's datasheets (Panda and FR3 differ). The Panda's are
# the robot description's; the FR3 is not modelled, so its limits live here, for the driver.
JOINT_LIMITS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "panda": (tuple(panda.Q_MIN.tolist()), tuple(panda.Q_MAX.tolist())),
    "fr3": ((-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
            (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)),
}


@dataclass(frozen=True)
class SafetyConfig:
    """Limits enforced on every command, plus the timeouts of the watchdogs.

    The speed limits hold for the camera and the end effector alike; franky's own Cartesian
    limits are set to the same values, so a command that slipped past these checks would be
    refused by franky rather than executed.
    """

    max_linear_speed: float = 0.1  # m/s, camera and end effector
    max_angular_speed: float = 0.5  # rad/s
    max_linear_accel: float = 0.5  # m/s^2
    max_angular_accel: float = 1.0  # rad/s^2
    # Fractions of Franka's joint velocity / acceleration / jerk limits for joint motions
    # (franky's relative dynamics factor).
    joint_velocity_scale: float = 0.2
    joint_accel_scale: float = 0.2
    joint_jerk_scale: float = 0.2
    camera_box: Box = field(default_factory=lambda: Box((0.1, -0.5, 0.1), (0.9, 0.5, 0.9)))
    tcp_box: Box = field(default_factory=lambda: Box((0.2, -0.4, 0.005), (0.8, 0.4, 0.7)))
    frame_timeout: float = 0.5  # s without a new depth frame before the arm is stopped
    motion_timeout: float = 30.0  # s a single joint trajectory may take
    stop_timeout: float = 2.0  # s to wait for a graceful stop before preempting the motion
    connect_timeout: float = 3.0  # s to reach the FCI ports
    settle_tolerance: float = 0.005  # rad, joint error accepted at the end of a trajectory
    settle_timeout: float = 1.5  # s to wait for the arm to settle on the last waypoint

    def __post_init__(self) -> None:
        positive = ("max_linear_speed", "max_angular_speed", "max_linear_accel", "max_angular_accel",
                    "frame_timeout", "motion_timeout", "stop_timeout", "connect_timeout",
                    "settle_tolerance", "settle_timeout")
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"safety.{name} must be a positive number, got {value}")
        for name in ("joint_velocity_scale", "joint_accel_scale", "joint_jerk_scale"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise InputError(f"safety.{name} is a fraction of Franka's limit in (0, 1], got {value}")


@dataclass(frozen=True)
class LimitedTwist:
    """A camera twist after the safety limits, with the end-effector twist that realises it."""

    camera: np.ndarray  # (6,) base frame, camera origin
    ee: np.ndarray  # (6,) base frame, end-effector origin (what franky commands)
    scale: float  # factor applied to the requested twist, in [0, 1]
    reasons: tuple[str, ...]  # which limits made scale < 1


def check_twist(twist: npt.ArrayLike, duration: float) -> tuple[np.ndarray, float]:
    """Validate a [vx, vy, vz, wx, wy, wz] twist and a positive duration."""
    t = np.asarray(twist, dtype=np.float64)
    if t.shape != (6,):
        raise InputError(f"twist must be [vx, vy, vz, wx, wy, wz] (6,), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"twist contains NaN or inf: {t.tolist()}")
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"twist duration must be a positive number of seconds, got {duration}")
    return t, float(duration)


def point_velocity(twist: np.ndarray, origin: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Linear velocity of ``point`` on a rigid body moving with ``twist`` given at ``origin``."""
    return twist[:3] + np.cross(twist[3:], np.asarray(point) - np.asarray(origin))


def camera_twist_to_ee(twist_cam: np.ndarray, p_cam: np.ndarray, p_ee: np.ndarray) -> np.ndarray:
    """Re-express a camera twist (base frame) as the twist of the end effector on the same body."""
    return np.concatenate([point_velocity(twist_cam, p_cam, p_ee), twist_cam[3:]])


def box_scale(point: np.ndarray, velocity: np.ndarray, duration: float, box: Box) -> float:
    """Largest s in [0, 1] keeping ``point + s * velocity * duration`` inside ``box``.

    On an axis where the point already lies outside, motion further out is blocked (s = 0)
    while motion back in is allowed, so the arm can always retreat into the box.
    """
    s = 1.0
    for p, d, lo, hi in zip(point, np.asarray(velocity) * duration, box.lower, box.upper):
        if d > 0:
            s = min(s, max(hi - p, 0.0) / d)
        elif d < 0:
            s = min(s, max(p - lo, 0.0) / -d)
    return s


def limit_camera_twist(twist_cam: np.ndarray, duration: float, T_base_cam: np.ndarray,
                       T_base_ee: np.ndarray, T_base_tcp: np.ndarray, cfg: SafetyConfig) -> LimitedTwist:
    """Scale a camera twist so speeds stay under the limits and camera and TCP stay in their boxes.

    The whole twist is scaled by one factor, so the direction the policy asked for is kept.
    """
    p_cam, p_ee, p_tcp = T_base_cam[:3, 3], T_base_ee[:3, 3], T_base_tcp[:3, 3]
    ee = camera_twist_to_ee(twist_cam, p_cam, p_ee)
    # The tiny margin keeps franky's per-axis check (same limits) from rejecting a rounded value.
    lin_max, ang_max = cfg.max_linear_speed * (1 - 1e-9), cfg.max_angular_speed * (1 - 1e-9)
    limits = {
        "camera linear speed": np.linalg.norm(twist_cam[:3]) / lin_max,
        "end-effector linear speed": np.linalg.norm(ee[:3]) / lin_max,
        "angular speed": np.linalg.norm(twist_cam[3:]) / ang_max,
    }
    factors = {name: 1.0 / ratio for name, ratio in limits.items() if ratio > 1.0}
    factors["camera box"] = box_scale(p_cam, twist_cam[:3], duration, cfg.camera_box)
    factors["TCP box"] = box_scale(p_tcp, point_velocity(twist_cam, p_cam, p_tcp), duration, cfg.tcp_box)
    scale = float(min(1.0, *factors.values()))
    reasons = tuple(name for name, f in factors.items() if f < 1.0 - 1e-6)  # not the rounding margin
    return LimitedTwist(twist_cam * scale, ee * scale, scale, reasons)


def check_joint_waypoints(waypoints: npt.ArrayLike, lower: Sequence[float], upper: Sequence[float]) -> np.ndarray:
    """Validate (M, 7) joint waypoints: finite, and inside the joint position limits."""
    q = np.asarray(waypoints, dtype=np.float64)
    if q.ndim == 1 and q.shape == (7,):
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 7 or q.shape[0] == 0:
        raise InputError(f"joint waypoints must have shape (M, 7) with M >= 1, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("joint waypoints contain NaN or inf")
    lo, hi = np.asarray(lower), np.asarray(upper)
    bad = np.argwhere((q < lo) | (q > hi))
    if bad.size:
        k, j = bad[0]
        raise UnsafeCommand(f"joint waypoint {k}: joint {j + 1} = {q[k, j]:.4f} rad is outside the limits "
                            f"[{lo[j]:.4f}, {hi[j]:.4f}]; no motion was sent")
    return q


def interpolate_waypoints(start: np.ndarray, waypoints: np.ndarray, step: float = 0.05) -> np.ndarray:
    """Joint configurations along straight joint-space segments, at most ``step`` rad apart."""
    path = [np.asarray(start, dtype=np.float64)[None]]
    prev = path[0][0]
    for q in waypoints:
        n = max(1, int(np.ceil(np.abs(q - prev).max() / step)))
        path.append(prev + (q - prev) * (np.arange(1, n + 1)[:, None] / n))
        prev = q
    return np.concatenate(path)


def parse_bbox(values: Sequence[float] | None = None, path: str | Path | None = None,
               workspace: Box = WORKSPACE) -> tuple[np.ndarray, np.ndarray]:
    """The target bbox (base frame) from ``--bbox`` numbers or a ``--bbox-file``, checked against the workspace.

    Args:
        values: ``XMIN YMIN ZMIN XMAX YMAX ZMAX`` in metres.
        path: YAML/JSON holding ``{min: [x, y, z], max: [x, y, z]}`` or the six numbers as a list.
        workspace: The TSDF workspace the box must lie in (``Box.check_bbox``).

    Returns:
        (bbox_min, bbox_max) as 3-vectors.
    """
    if (values is None) == (path is None):
        raise InputError("give the target box either as --bbox XMIN YMIN ZMIN XMAX YMAX ZMAX or as --bbox-file")
    name = "--bbox"
    if path is not None:
        p, name = Path(path), f"bbox file {path}"
        if not p.is_file():
            raise InputError(f"{name} does not exist; write 'min: [x, y, z]' and 'max: [x, y, z]' to it")
        try:
            data = yaml.safe_load(p.read_text())
        except yaml.YAMLError as e:
            raise InputError(f"{name} is not valid YAML/JSON: {e}") from e
        if isinstance(data, dict) and {"min", "max"} <= data.keys():
            values = [*data["min"], *data["max"]]
        elif isinstance(data, list):
            values = data
        else:
            raise InputError(f"{name} must hold 'min: [x, y, z]' and 'max: [x, y, z]' or a list of 6 numbers")
    try:
        v = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as e:
        raise InputError(f"{name} must be 6 numbers XMIN YMIN ZMIN XMAX YMAX ZMAX: {e}") from e
    if v.shape != (6,):
        raise InputError(f"{name} needs 6 numbers XMIN YMIN ZMIN XMAX YMAX ZMAX, got {v.size}")
    return workspace.check_bbox(v[:3], v[3:], name=name)


def check_camera_resolution(camera: Intrinsics, ig_downsample: float, min_rays: tuple[int, int] = (32, 24)) -> Intrinsics:
    """The information-gain ray grid of ``camera``; raise if it is too coarse for the policy.

    The policy integrates every depth pixel into the TSDF, but casts information-gain rays on
    a grid ``ig_downsample`` times coarser than the image (the paper: 64x48 rays for 640x480).
    A depth mode or decimation that leaves fewer than ``min_rays`` rays (half the paper's
    grid by default) would make view selection meaningless.
    """
    grid = camera.downsampled(ig_downsample)
    if grid.width < min_rays[0] or grid.height < min_rays[1]:
        raise InputError(
            f"the depth stream is {camera.width}x{camera.height}, which gives only {grid.width}x{grid.height} "
            f"information-gain rays at ig_downsample={ig_downsample:g}; the policy needs at least "
            f"{min_rays[0]}x{min_rays[1]}: choose a larger depth mode (camera.width/height), less decimation "
            "or a smaller ig_downsample"
        )
    return grid
