"""Hand-eye calibration file: format, rigidity checks and clear errors (no hardware needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from nbv_mj.errors import InputError
from nbv_mj.geometry import check_rigid, make_pose
from nbv_mj.hardware.calibration import load_hand_eye, save_hand_eye
from nbv_mj.paths import asset_path

EXAMPLE = asset_path("calibration", "example_hand_eye.yaml")


def write(tmp_path: Path, data: object, name: str = "hand_eye.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def test_example_file_loads_only_when_allowed() -> None:
    calib = load_hand_eye(EXAMPLE, allow_example=True)
    check_rigid(calib.T_flange_cam)
    assert calib.example
    # The documented values: -45 deg about z, camera 4.5 cm down the flange axis.
    np.testing.assert_allclose(calib.T_flange_cam[:3, 3], [0.0495, -0.0495, 0.045])
    np.testing.assert_allclose(calib.T_flange_cam[:3, 2], [0, 0, 1], atol=1e-7)
    with pytest.raises(InputError, match="example calibration"):
        load_hand_eye(EXAMPLE)


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    T = make_pose(Rotation.from_euler("xyz", [0.1, -0.2, 2.0]).as_matrix(), [0.05, -0.03, 0.04])
    path = save_hand_eye(tmp_path / "cal.yaml", T, camera_serial="123", method="test")
    calib = load_hand_eye(path)
    np.testing.assert_allclose(calib.T_flange_cam, T, atol=1e-12)
    assert calib.camera_serial == "123" and calib.method == "test" and not calib.example


def test_matrix_form(tmp_path: Path) -> None:
    T = make_pose(Rotation.from_euler("z", 0.3).as_matrix(), [0.01, 0.02, 0.03])
    calib = load_hand_eye(write(tmp_path, {"T_flange_cam": {"matrix": T.tolist()}}))
    np.testing.assert_allclose(calib.T_flange_cam, T)


def test_missing_file_names_the_path_and_the_fix(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"does not exist.*docs/hardware.md"):
        load_hand_eye(tmp_path / "nope.yaml")


@pytest.mark.parametrize("node, message", [
    ({"matrix": (2 * np.eye(4)).tolist()}, "not orthonormal"),
    ({"matrix": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()}, "det"),
    ({"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "4x4"),
    ({"translation": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 2]}, "norm 2"),
    ({"translation": [0, 0], "quaternion_xyzw": [0, 0, 0, 1]}, "3 finite numbers"),
    ({"translation": [0, 0, float("nan")], "quaternion_xyzw": [0, 0, 0, 1]}, "3 finite numbers"),
    ({"translation": [0, 0, 0]}, "quaternion_xyzw"),
])
def test_not_rigid_or_malformed_is_rejected(tmp_path: Path, node: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        load_hand_eye(write(tmp_path, {"T_flange_cam": node}))


def test_bad_yaml_and_missing_entry(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not valid YAML"):
        load_hand_eye(write(tmp_path, "T_flange_cam: [unclosed", "bad.yaml"))
    with pytest.raises(InputError, match="no 'T_flange_cam'"):
        load_hand_eye(write(tmp_path, {"something": 1}, "empty.yaml"))
    with pytest.raises(InputError, match="version"):
        load_hand_eye(write(tmp_path, {"version": 2, "T_flange_cam": {"matrix": np.eye(4).tolist()}}, "v2.yaml"))


def test_slightly_unnormalised_quaternion_is_accepted(tmp_path: Path) -> None:
    q = np.array([0.0, 0.0, -0.3827, 0.9239])  # 4 digits, as people type them
    calib = load_hand_eye(write(tmp_path, {"T_flange_cam": {"translation": [0, 0, 0.05], "quaternion_xyzw": q.tolist()}}))
    check_rigid(calib.T_flange_cam)
    np.testing.assert_allclose(calib.T_flange_cam[:3, 3], [0.0, 0.0, 0.05])
    turn = Rotation.from_rotvec([0.0, 0.0, -np.pi / 4]).as_matrix()  # the quaternion's -45 deg about z
    np.testing.assert_allclose(calib.T_flange_cam[:3, :3], turn, atol=1e-4)
