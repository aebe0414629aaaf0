"""The hardware's safety math (pure): camera twists mapped to the end-effector, speed limits that
scale the whole twist, the camera and TCP boxes, joint waypoint checks, the target box, and the
camera resolution the policy needs."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from nbv_mj.errors import InputError
from nbv_mj.geometry import Box, Intrinsics, make_pose
from nbv_mj.hardware import SafetyConfig, UnsafeCommand, check_camera_resolution, parse_bbox
from nbv_mj.hardware.safety import (
    JOINT_LIMITS,
    box_scale,
    camera_twist_to_ee,
    check_joint_waypoints,
    limit_camera_twist,
    point_velocity,
)


def test_camera_twist_to_ee_matches_rigid_body_motion() -> None:
    rng = np.random.default_rng(0)
    twist = rng.normal(size=6) * [0.05, 0.05, 0.05, 0.4, 0.4, 0.4]
    p_cam, p_ee = np.array([0.5, 0.1, 0.4]), np.array([0.45, 0.05, 0.35])
    dt = 1e-6
    # Move the body: rotate the camera-to-EE lever arm, translate with the camera's velocity.
    R = Rotation.from_rotvec(twist[3:] * dt).as_matrix()
    p_ee_next = p_cam + twist[:3] * dt + R @ (p_ee - p_cam)
    ee = camera_twist_to_ee(twist, p_cam, p_ee)
    np.testing.assert_allclose(ee[:3], (p_ee_next - p_ee) / dt, atol=1e-6)
    np.testing.assert_allclose(ee[3:], twist[3:])


def test_speed_limits_scale_the_whole_twist() -> None:
    cfg = SafetyConfig(max_linear_speed=0.1, max_angular_speed=0.5)
    T_cam = make_pose(np.eye(3), [0.5, 0.0, 0.4])
    T_ee = make_pose(np.eye(3), [0.5, 0.0, 0.3])
    twist = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.2])
    out = limit_camera_twist(twist, 0.1, T_cam, T_ee, T_ee, cfg)
    assert out.scale == pytest.approx(0.25, rel=1e-6)
    np.testing.assert_allclose(out.camera, twist * out.scale)  # direction kept
    assert "camera linear speed" in out.reasons
    # A pure rotation about the camera moves the EE: its speed is limited too.
    spin = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    far_ee = make_pose(np.eye(3), [0.5, 0.0, -0.1])  # 0.5 m lever arm -> 0.25 m/s at the EE
    out = limit_camera_twist(spin, 0.1, T_cam, far_ee, far_ee, cfg)
    assert np.linalg.norm(out.ee[:3]) <= 0.1 + 1e-9 and out.reasons == ("end-effector linear speed",)


def test_box_scale_blocks_leaving_and_allows_returning() -> None:
    box = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert box_scale(np.array([0.5, 0.5, 0.5]), np.array([0.1, 0, 0]), 1.0, box) == 1.0
    assert box_scale(np.array([0.95, 0.5, 0.5]), np.array([0.1, 0, 0]), 1.0, box) == pytest.approx(0.5)
    assert box_scale(np.array([1.2, 0.5, 0.5]), np.array([0.1, 0, 0]), 1.0, box) == 0.0
    assert box_scale(np.array([1.2, 0.5, 0.5]), np.array([-0.1, 0, 0]), 1.0, box) == 1.0


def test_tcp_box_limits_a_camera_twist() -> None:
    cfg = SafetyConfig(tcp_box=Box((0.2, -0.4, 0.05), (0.8, 0.4, 0.7)))
    T_cam = make_pose(np.eye(3), [0.5, 0.0, 0.3])
    T_tcp = make_pose(np.eye(3), [0.5, 0.0, 0.06])  # 1 cm above the TCP floor
    out = limit_camera_twist(np.array([0.0, 0.0, -0.05, 0, 0, 0]), 0.4, T_cam, T_tcp, T_tcp, cfg)
    assert out.reasons == ("TCP box",) and out.scale == pytest.approx(0.5)
    p_next = T_tcp[:3, 3] + point_velocity(out.camera, T_cam[:3, 3], T_tcp[:3, 3]) * 0.4
    assert p_next[2] >= 0.05 - 1e-9


def test_joint_waypoint_checks() -> None:
    lo, hi = JOINT_LIMITS["panda"]
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    assert check_joint_waypoints(home, lo, hi).shape == (1, 7)
    with pytest.raises(InputError, match=r"\(M, 7\)"):
        check_joint_waypoints(np.zeros((3, 6)), lo, hi)
    with pytest.raises(InputError, match="NaN"):
        check_joint_waypoints(np.full((1, 7), np.nan), lo, hi)
    with pytest.raises(UnsafeCommand, match="joint 4"):
        check_joint_waypoints(home + [0, 0, 0, 3.0, 0, 0, 0], lo, hi)


def test_parse_bbox(tmp_path: Path) -> None:
    lo, hi = parse_bbox([0.45, -0.05, 0.0, 0.55, 0.05, 0.1])
    np.testing.assert_allclose(hi - lo, [0.1, 0.1, 0.1])
    f = tmp_path / "box.yaml"
    f.write_text(yaml.safe_dump({"min": [0.45, -0.05, 0.0], "max": [0.55, 0.05, 0.1]}))
    np.testing.assert_allclose(parse_bbox(path=f)[0], lo)
    f.write_text("[0.45, -0.05, 0.0, 0.55, 0.05, 0.1]")
    np.testing.assert_allclose(parse_bbox(path=f)[1], hi)
    with pytest.raises(InputError, match="outside the workspace"):
        parse_bbox([1.0, 1.0, 0.0, 1.1, 1.1, 0.1])
    with pytest.raises(InputError, match="6 numbers"):
        parse_bbox([0.4, 0.0, 0.0])
    with pytest.raises(InputError, match="does not exist"):
        parse_bbox(path=tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="either"):
        parse_bbox()


def test_resolution_check_for_the_policy() -> None:
    grid = check_camera_resolution(Intrinsics(), 10.0)
    assert (grid.width, grid.height) == (64, 48)
    check_camera_resolution(Intrinsics.centred(848, 480, 420.0), 10.0)
    with pytest.raises(InputError, match="information-gain rays"):
        check_camera_resolution(Intrinsics.centred(160, 120, 135.0), 10.0)
