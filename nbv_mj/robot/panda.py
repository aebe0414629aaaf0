"""The Franka Panda: names, limits, frames and the MJCF builders for ``assets/panda/``.

The limits are Franka's published datasheet values; the MJCF and the hardware driver use the
same numbers, and ``tests/test_panda.py`` checks that the MJCF agrees. Poses follow the team conventions: the base
frame is MuJoCo's world frame, ``tcp`` has z = approach and x = finger closing direction.

Gripper: the ``gripper`` actuator is a force-limited servo on the opening width (tendon
``finger_width`` = left + right finger travel, 0 to 0.08 m). ``ctrl`` is the target width in
metres; the force on each finger is clipped to the grasp force (``actuator_forcerange``).
Opening: ``ctrl = width``. Grasping with force F: ``set_grasp_force(model, F)`` and
``ctrl = GRASP_CTRL`` (below any object), so the fingers squeeze with a constant F.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, make_pose
from nbv_mj.paths import asset_path

if TYPE_CHECKING:  # the hardware driver reads the limits and frames without MuJoCo installed
    import mujoco

ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
ARM_ACTUATORS: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
LINK_BODIES: tuple[str, ...] = tuple(f"link{i}" for i in range(8))
FINGER_JOINTS: tuple[str, str] = ("left_finger_joint", "right_finger_joint")
FINGER_BODIES: tuple[str, str] = ("left_finger", "right_finger")
PAD_GEOMS: tuple[str, str] = ("left_finger_pad", "right_finger_pad")
GRIPPER_ACTUATOR = "gripper"
GRIPPER_TENDON = "finger_width"
HAND_BODY = "hand"
TCP_SITE = "tcp"
FLANGE_SITE = "flange"
CAMERA = "wrist_camera"
HOME_KEY = "home"

# Franka's datasheet (rad, rad/s, rad/s^2, rad/s^3, Nm).
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)

# Modified DH (Craig) parameters, one row per joint, as published by Franka.
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])
FLANGE_D = 0.107

# Home: the wrist camera looks at the workspace centre (0.5, 0, 0.1) from 0.55 m, tilted 20 deg
# from vertical towards +x, fingers along the base y axis (solved once with the MJCF kinematics).
HOME = np.array([0.0, -1.062, 0.0, -2.415, 0.0, 1.702, 0.785])

HAND_YAW = -np.pi / 4  # the hand is mounted on the flange rotated -45 deg about z
TCP_OFFSET = 0.1034  # flange -> TCP along z (m), Franka's value
FINGER_MAX = 0.04  # travel of each finger (m)
PAD_HEIGHT = 0.0185  # the rubber fingertip along the approach (m): the hand's shortest stack
MAX_WIDTH = 2 * FINGER_MAX
MAX_GRASP_FORCE = 70.0  # continuous force of the Franka Hand (N)
DEFAULT_GRASP_FORCE = 20.0
GRASP_CTRL = -0.02  # width command for a force-limited grasp: below any object's width


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


T_FLANGE_HAND = make_pose(_rot_z(HAND_YAW), [0.0, 0.0, 0.0])
T_HAND_TCP = make_pose(_rot_z(np.pi / 2), [0.0, 0.0, TCP_OFFSET])  # x_tcp = hand y (closing)
T_FLANGE_TCP = T_FLANGE_HAND @ T_HAND_TCP

# Camera optical centre in the hand frame (matches hand_body.xml) and its optical axes.
CAMERA_POS_HAND = np.array([0.055, 0.0, 0.0576])
T_HAND_CAM = make_pose(np.column_stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                       CAMERA_POS_HAND)

# Pixel pitch used to express pixel intrinsics as MuJoCo "length" units; it cancels out.
_PIXEL_PITCH = 1e-5


def check_grasp_force(force: float) -> float:
    """Return ``force`` as a float, or raise if it is outside (0, MAX_GRASP_FORCE] N."""
    f = float(force)
    if not (np.isfinite(f) and 0.0 < f <= MAX_GRASP_FORCE):
        raise InputError(f"grasp force must be in (0, {MAX_GRASP_FORCE}] N, got {force}")
    return f


def check_width(width: float) -> float:
    """Return ``width`` as a float, or raise if it is outside [0, MAX_WIDTH] m."""
    w = float(width)
    if not (np.isfinite(w) and 0.0 <= w <= MAX_WIDTH):
        raise InputError(f"gripper width must be in [0, {MAX_WIDTH}] m, got {width}")
    return w


def mujoco_principal_pixel(intrinsics: Intrinsics) -> tuple[float, float]:
    """MuJoCo's principal-point offset (pixels) for our ``cx, cy``.

    Our pixel centres sit at integer coordinates, so the image centre is ((W-1)/2, (H-1)/2).
    MuJoCo shifts the frustum so the optical axis lands ``offset`` pixels left/up of the
    centre for a positive offset (checked by rendering in tests/test_camera.py).
    """
    return ((intrinsics.width - 1) / 2.0 - intrinsics.cx, (intrinsics.height - 1) / 2.0 - intrinsics.cy)


def set_camera_intrinsics(camera: mujoco.MjsCamera, intrinsics: Intrinsics) -> None:
    """Make a spec camera render exactly ``intrinsics`` (resolution, fx, fy, cx, cy).

    near/far are global in MuJoCo (``visual.map``); DepthCamera sets them per render.
    """
    w, h = intrinsics.width, intrinsics.height
    camera.resolution = [w, h]
    camera.sensor_size = [w * _PIXEL_PITCH, h * _PIXEL_PITCH]
    camera.focal_pixel = [intrinsics.fx, intrinsics.fy]
    camera.principal_pixel = list(mujoco_principal_pixel(intrinsics))


def apply_camera_intrinsics(model: mujoco.MjModel, camera_id: int, intrinsics: Intrinsics) -> None:
    """Same as :func:`set_camera_intrinsics`, on a compiled model (takes effect at the next render)."""
    w, h = intrinsics.width, intrinsics.height
    px, py = mujoco_principal_pixel(intrinsics)
    model.cam_resolution[camera_id] = [w, h]
    model.cam_sensorsize[camera_id] = [w * _PIXEL_PITCH, h * _PIXEL_PITCH]
    model.cam_intrinsic[camera_id] = [intrinsics.fx * _PIXEL_PITCH, intrinsics.fy * _PIXEL_PITCH,
                                      px * _PIXEL_PITCH, py * _PIXEL_PITCH]
    model.cam_fovy[camera_id] = np.degrees(2 * np.arctan2(h / 2.0, intrinsics.fy))


def _load_spec(filename: str, intrinsics: Intrinsics | None, grasp_force: float) -> mujoco.MjSpec:
    import mujoco  # here, not at the top: see TYPE_CHECKING above

    spec = mujoco.MjSpec.from_file(str(asset_path("panda", filename)))
    set_camera_intrinsics(spec.camera(CAMERA), intrinsics or Intrinsics())
    f = check_grasp_force(grasp_force)
    spec.actuator(GRIPPER_ACTUATOR).forcerange = [-f, f]
    return spec


def panda_spec(intrinsics: Intrinsics | None = None,
               grasp_force: float = DEFAULT_GRASP_FORCE) -> mujoco.MjSpec:
    """The Panda with hand and wrist camera (``assets/panda/panda.xml``) as an editable spec."""
    return _load_spec("panda.xml", intrinsics, grasp_force)


def hand_spec(intrinsics: Intrinsics | None = None,
              grasp_force: float = DEFAULT_GRASP_FORCE) -> mujoco.MjSpec:
    """The Franka Hand with its camera alone (``assets/panda/hand.xml``), body ``hand`` unjointed."""
    return _load_spec("hand.xml", intrinsics, grasp_force)


def set_grasp_force(model: mujoco.MjModel, force: float) -> None:
    """Set the constant grasp force (N per finger) of a compiled model's gripper."""
    f = check_grasp_force(force)
    model.actuator_forcerange[model.actuator(GRIPPER_ACTUATOR).id] = [-f, f]


def gripper_width(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Current opening width (m) between the finger pads."""
    return float(data.ten_length[model.tendon(GRIPPER_TENDON).id])


def arm_qpos_ids(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the 7 arm joints, in order."""
    return np.array([model.joint(n).qposadr[0] for n in ARM_JOINTS])


def arm_dof_ids(model: mujoco.MjModel) -> np.ndarray:
    """qvel/dof addresses of the 7 arm joints, in order."""
    return np.array([model.joint(n).dofadr[0] for n in ARM_JOINTS])


def arm_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the 7 arm position actuators, in order."""
    return np.array([model.actuator(n).id for n in ARM_ACTUATORS])
