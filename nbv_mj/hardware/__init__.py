"""Hardware driver: a Franka arm through franky and a wrist RealSense through pyrealsense2.

Importing this package needs neither driver library; they are imported when a robot or camera
is built (``pip install -e '.[hardware]'``). See docs/hardware.md.
"""

from nbv_mj.hardware.calibration import HandEyeCalibration, load_hand_eye, save_hand_eye
from nbv_mj.hardware.config import CameraConfig, GripperConfig, HardwareConfig
from nbv_mj.hardware.errors import CameraTimeout, HardwareError, Interrupted, SafetyStop, UnsafeCommand
from nbv_mj.hardware.robot import FrankaRobot, make_franka_robot
from nbv_mj.hardware.safety import SafetyConfig, check_camera_resolution, parse_bbox

__all__ = [
    "CameraConfig", "CameraTimeout", "FrankaRobot", "GripperConfig", "HandEyeCalibration",
    "HardwareConfig", "HardwareError", "Interrupted", "SafetyConfig", "SafetyStop", "UnsafeCommand",
    "check_camera_resolution", "load_hand_eye", "make_franka_robot", "parse_bbox", "save_hand_eye",
]
