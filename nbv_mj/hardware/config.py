"""Configuration of the hardware driver: arm host, calibration file, camera, gripper, safety."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nbv_mj.errors import ConfigError, InputError
from nbv_mj.geometry import Box, check_rigid, make_pose
from nbv_mj.hardware.safety import JOINT_LIMITS, SafetyConfig
from nbv_mj.robot import panda
from nbv_mj.workspace import WORKSPACE

# Franka's end-effector frame closes its fingers along its y axis; nbv_mj's TCP closes along
# x with the same approach axis z, hence a quarter turn about z.
DEFAULT_T_EE_TCP = make_pose([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])


@dataclass(frozen=True)
class CameraConfig:
    """RealSense depth stream settings.

    ``decimation`` > 1 enables the decimation filter (the image and intrinsics shrink by that
    factor); the spatial and temporal filters are librealsense's edge-preserving smoothers.
    Depth outside [near, far] metres is set to 0 ("no measurement").
    """

    serial: str | None = None  # None: the only connected camera
    width: int = 640
    height: int = 480
    fps: int = 30
    decimation: int = 1
    spatial_filter: bool = False
    temporal_filter: bool = False
    near: float = 0.1
    far: float = 1.5
    max_pose_gap: float = 0.05  # s between a frame's time and the nearest buffered arm pose
    first_frame_timeout: float = 5.0  # s to wait for the first frame after starting

    def __post_init__(self) -> None:
        for name in ("width", "height", "fps", "decimation"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ConfigError(f"camera.{name} must be a positive integer, got {value!r}")
        if not 0 < self.near < self.far:
            raise ConfigError(f"camera needs 0 < near < far, got near={self.near}, far={self.far}")
        if not (self.max_pose_gap > 0 and self.first_frame_timeout > 0):
            raise ConfigError("camera.max_pose_gap and camera.first_frame_timeout must be positive")


@dataclass(frozen=True)
class GripperConfig:
    """Franka Hand settings: speeds in m/s, force in N, widths in m."""

    speed: float = 0.1
    grasp_speed: float = 0.05
    max_force: float = panda.MAX_GRASP_FORCE  # the Franka Hand's continuous force
    grasp_width: float = 0.0  # target width of grasp(); the fingers stop on the object
    epsilon_inner: float = 0.005
    epsilon_outer: float = panda.MAX_WIDTH  # accept any stop between grasp_width and fully open
    timeout: float = 10.0  # s for one gripper command

    def __post_init__(self) -> None:
        for name in ("speed", "grasp_speed", "max_force", "timeout"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"gripper.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class HardwareConfig:
    """Everything ``make_franka_robot`` needs to drive a real Franka with a wrist RealSense.

    Attributes:
        host: The FCI hostname or IP address of the arm (Desk's address, FCI activated).
        calibration: Hand-eye YAML file (``nbv_mj.hardware.calibration``).
        dry_run: Perceive and plan on the real camera and arm state but send no motion.
        confirm_motion: Ask the operator on the terminal before the first motion (and after each
            ``require_confirmation()``); the paper's ``--wait-for-input``.
        arm: ``"panda"`` or ``"fr3"``, selects the joint position limits.
        workspace: The TSDF workspace in the base frame; a target bbox must lie inside it.
        ig_downsample: The policy's information-gain ray-grid factor (PolicyConfig.ig_downsample);
            the depth stream must leave enough rays (``check_camera_resolution``). None skips it.
        realtime: Require a realtime kernel (libfranka's ``Enforce``); False for simulators.
        allow_example_calibration: Accept a calibration file marked ``example: true``.
        T_ee_tcp: nbv_mj's TCP frame in Franka's end-effector frame (see DEFAULT_T_EE_TCP).
        pose_rate: Hz of the arm-pose buffer used to match depth frames to camera poses.
    """

    host: str
    calibration: str | Path
    dry_run: bool = False
    confirm_motion: bool = True
    arm: str = "panda"
    workspace: Box = WORKSPACE
    ig_downsample: float | None = 10.0
    realtime: bool = True
    allow_example_calibration: bool = False
    T_ee_tcp: np.ndarray = field(default_factory=lambda: DEFAULT_T_EE_TCP.copy())
    pose_rate: float = 100.0
    camera: CameraConfig = field(default_factory=CameraConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.host, str) or not self.host.strip():
            raise InputError("hardware host must be the arm's FCI hostname or IP, got an empty value")
        if self.arm not in JOINT_LIMITS:
            raise ConfigError(f"arm must be one of {sorted(JOINT_LIMITS)}, got {self.arm!r}")
        object.__setattr__(self, "T_ee_tcp", check_rigid(self.T_ee_tcp, "T_ee_tcp"))
        if not self.pose_rate > 0:
            raise ConfigError(f"pose_rate must be positive, got {self.pose_rate}")
        if self.ig_downsample is not None and not self.ig_downsample >= 1:
            raise ConfigError(f"ig_downsample must be >= 1, got {self.ig_downsample}")
        # The cube itself must be reachable: its footprint inside the TCP box.
        ws, tcp = self.workspace, self.safety.tcp_box
        if not (np.all(np.asarray(ws.lower[:2]) >= tcp.lower[:2]) and np.all(np.asarray(ws.upper[:2]) <= tcp.upper[:2])):
            raise InputError(f"workspace {ws} is not inside the TCP safety box {tcp} in x and y; "
                             "enlarge safety.tcp_box or move the workspace")

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint position limits of the configured arm."""
        lo, hi = JOINT_LIMITS[self.arm]
        return np.asarray(lo), np.asarray(hi)
