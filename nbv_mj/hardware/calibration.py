"""Hand-eye calibration file: the pose of the depth camera's optical frame in the flange frame.

The file is YAML (see ``assets/calibration/example_hand_eye.yaml`` and ``docs/hardware.md``)::

    version: 1
    T_flange_cam:                       # p_flange = T_flange_cam @ p_cam
      translation: [0.0412, -0.0325, 0.0467]        # metres, flange frame
      quaternion_xyzw: [0.0, 0.0, -0.3827, 0.9239]  # unit quaternion, or instead:
      # matrix: [[r11, r12, r13, tx], [r21, r22, r23, ty], [r31, r32, r33, tz], [0, 0, 0, 1]]
    camera_serial: "123456789012"       # optional; the driver refuses a different camera
    method: "OpenCV calibrateHandEye (Park), 18 poses"  # optional free text
    example: true                       # only in example files: refused on a real run

The flange (libfranka's ``F`` frame) is used rather than the end effector because the end
effector's offset is a setting in Desk, while the camera is screwed to the flange side of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from nbv_mj.errors import InputError
from nbv_mj.geometry import check_rigid, make_pose

# A written quaternion must be unit length to this tolerance before it is normalised, so a
# typo is caught instead of silently rescaled.
QUATERNION_NORM_TOLERANCE = 1e-3


@dataclass(frozen=True)
class HandEyeCalibration:
    """A validated hand-eye extrinsic and where it came from."""

    T_flange_cam: np.ndarray
    path: Path
    camera_serial: str | None = None
    method: str | None = None
    example: bool = False


def _parse_transform(node: object, path: Path) -> np.ndarray:
    if not isinstance(node, dict):
        raise InputError(f"{path}: 'T_flange_cam' must be a mapping with 'translation' + "
                         "'quaternion_xyzw' or with 'matrix'")
    name = f"{path}: T_flange_cam"
    if "matrix" in node:
        try:
            T = np.asarray(node["matrix"], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InputError(f"{name}.matrix must be a 4x4 list of numbers: {e}") from e
        return check_rigid(T, f"{name}.matrix")
    if "translation" not in node or "quaternion_xyzw" not in node:
        raise InputError(f"{name} needs 'translation' and 'quaternion_xyzw' (or 'matrix')")
    try:
        t = np.asarray(node["translation"], dtype=np.float64)
        q = np.asarray(node["quaternion_xyzw"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name}: translation and quaternion_xyzw must be lists of numbers: {e}") from e
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise InputError(f"{name}.translation must be 3 finite numbers (metres), got {node['translation']}")
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise InputError(f"{name}.quaternion_xyzw must be 4 finite numbers, got {node['quaternion_xyzw']}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InputError(f"{name}.quaternion_xyzw has norm {norm:.6f}, not 1: it is not a rotation "
                         "(check the order x, y, z, w and the digits)")
    return check_rigid(make_pose(Rotation.from_quat(q / norm).as_matrix(), t), name)


def load_hand_eye(path: str | Path, allow_example: bool = False) -> HandEyeCalibration:
    """Read and validate a hand-eye calibration file.

    Args:
        path: The YAML file.
        allow_example: Accept a file marked ``example: true`` (tests and dry runs only).

    Raises:
        InputError: The file is missing, malformed, not a rigid transform, or an example.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(
            f"hand-eye calibration file {p} does not exist; create it with an eye-in-hand "
            "calibration (docs/hardware.md, 'Hand-eye calibration') and pass its path"
        )
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise InputError(f"hand-eye calibration file {p} is not valid YAML: {e}") from e
    if not isinstance(data, dict) or "T_flange_cam" not in data:
        raise InputError(f"hand-eye calibration file {p} has no 'T_flange_cam' entry (see docs/hardware.md)")
    if data.get("version", 1) != 1:
        raise InputError(f"{p}: unsupported calibration version {data.get('version')}; this driver reads version 1")
    example = bool(data.get("example", False))
    if example and not allow_example:
        raise InputError(f"{p} is an example calibration, not a measurement of your camera mount; "
                         "calibrate the camera (docs/hardware.md) and pass your own file")
    serial = data.get("camera_serial")
    return HandEyeCalibration(
        T_flange_cam=_parse_transform(data["T_flange_cam"], p),
        path=p,
        camera_serial=None if serial is None else str(serial),
        method=None if data.get("method") is None else str(data["method"]),
        example=example,
    )


def save_hand_eye(path: str | Path, T_flange_cam: np.ndarray, camera_serial: str | None = None,
                  method: str | None = None) -> Path:
    """Write a calibration in the format ``load_hand_eye`` reads (for a calibration script)."""
    T = check_rigid(T_flange_cam, "T_flange_cam")
    data: dict[str, object] = {
        "version": 1,
        "T_flange_cam": {
            "translation": [float(v) for v in T[:3, 3]],
            "quaternion_xyzw": [float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat()],
        },
    }
    if camera_serial is not None:
        data["camera_serial"] = str(camera_serial)
    if method is not None:
        data["method"] = method
    p = Path(path)
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p
