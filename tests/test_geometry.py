import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import (
    Box,
    Intrinsics,
    check_depth,
    check_rigid,
    check_rigid_batch,
    invert,
    look_at,
    steeper_approach,
)


def test_look_at_points_optical_axis_at_target():
    T = look_at([0.5, 0.2, 0.6], [0.5, 0.0, 0.0])
    z = T[:3, 2]
    expected = np.array([0.0, -0.2, -0.6]) / np.linalg.norm([0.0, -0.2, -0.6])
    assert np.allclose(z, expected)
    check_rigid(T)
    assert np.allclose(invert(T) @ T, np.eye(4))


def test_look_at_straight_down_is_well_defined():
    T = look_at([0.5, 0.0, 0.6], [0.5, 0.0, 0.0], up=(0, 0, 1))
    assert np.allclose(T[:3, 2], [0, 0, -1])
    check_rigid(T)


@pytest.mark.parametrize("bad, match", [
    (np.diag([1.0, 1.0, 1.0, 0.0]), "last row"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), "det"),
    (np.full((4, 4), np.nan), "NaN"),
    (np.eye(3), "4x4"),
])
def test_non_rigid_poses_are_rejected(bad, match):
    with pytest.raises(InputError, match=match):
        check_rigid(bad)


def test_empty_pose_batch_is_rejected():
    with pytest.raises(InputError, match="K = 0"):
        check_rigid_batch(np.zeros((0, 4, 4)))


@pytest.mark.parametrize("kwargs, match", [
    (dict(fx=-1.0), "focal"), (dict(near=0.5, far=0.1), "near < far"),
    (dict(cx=1000.0), "principal point"), (dict(width=0), "positive"),
])
def test_invalid_intrinsics(kwargs, match):
    with pytest.raises(InputError, match=match):
        Intrinsics(**kwargs)


def test_downsampled_intrinsics_keep_the_field_of_view():
    intr = Intrinsics()
    d = intr.downsampled(10)
    assert (d.width, d.height) == (64, 48)
    assert np.isclose(d.width / d.fx, intr.width / intr.fx)
    with pytest.raises(InputError, match="downsample"):
        intr.downsampled(0.5)


def test_depth_checks():
    good = np.full((4, 4), 0.5, dtype=np.float32)
    good[0, 0] = np.nan
    assert check_depth(good).dtype == np.float32
    with pytest.raises(InputError, match="millimetres"):
        check_depth(np.full((4, 4), 500.0, dtype=np.float32))
    with pytest.raises(InputError, match="dtype"):
        check_depth(np.full((4, 4), 500, dtype=np.uint16))
    with pytest.raises(InputError, match="2-D"):
        check_depth(np.zeros((4, 4, 1), dtype=np.float32))
    with pytest.raises(InputError, match="negative"):
        check_depth(-good)


@pytest.mark.parametrize("lower, upper, match", [
    ((0.0, 0.0), (1.0, 1.0, 1.0), "3-vectors"),
    ((0.0, np.nan, 0.0), (1.0, 1.0, 1.0), "finite"),
    ((0.0, 0.0, 1.0), (1.0, 1.0, 1.0), "lower < upper"),
])
def test_invalid_boxes_are_rejected(lower, upper, match):
    with pytest.raises(InputError, match=match):
        Box(lower, upper)


def test_box_contains_points_with_a_margin():
    box = Box((0.0, 0.0, 0.0), (1.0, 2.0, 1.0))
    assert box.lower == (0.0, 0.0, 0.0) and all(isinstance(v, float) for v in box.upper)
    assert box.contains([1.0, 2.0, 0.0])  # the boundary is inside
    assert box.contains([[0.5, 1.0, 0.5], [0.1, 0.1, 0.1]])
    assert not box.contains([[0.5, 1.0, 0.5], [1.01, 0.1, 0.1]])  # every point must be inside
    assert box.contains([1.01, 0.1, 0.1], margin=0.02)
    assert not box.contains([0.5, 0.5, -0.02], margin=0.01)
    assert np.allclose(box.centre, [0.5, 1.0, 0.5])


def test_only_a_cube_has_a_size():
    assert Box((0.35, -0.15, 0.0), (0.65, 0.15, 0.3)).size == 0.65 - 0.35
    with pytest.raises(InputError, match="not a cube"):
        Box((0.0, 0.0, 0.0), (1.0, 2.0, 1.0)).size


@pytest.mark.parametrize("lo, hi, match", [
    ([0.5, 0.0], [0.6, 0.1, 0.1], "3-vectors"),
    ([0.5, 0.0, np.inf], [0.6, 0.1, 0.1], "NaN or inf"),
    ([0.5, 0.0, 0.1], [0.6, 0.1, 0.1], "empty or inverted"),
    ([0.9, 0.0, 0.0], [1.0, 0.1, 0.1], "outside the workspace"),
])
def test_check_bbox_rejects_bad_target_boxes(lo, hi, match):
    with pytest.raises(InputError, match=match):
        Box((0.35, -0.15, 0.0), (0.65, 0.15, 0.3)).check_bbox(lo, hi)


def test_check_bbox_allows_the_margin():
    box = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    lo, hi = box.check_bbox([-0.04, 0.0, 0.0], [0.5, 0.5, 0.5])
    assert lo.shape == hi.shape == (3,)
    with pytest.raises(InputError, match="outside"):
        box.check_bbox([-0.04, 0.0, 0.0], [0.5, 0.5, 0.5], margin=0.01)


def test_steeper_keeps_the_contacts_and_stops_at_straight_down(tilted_tcp_pose):
    T = tilted_tcp_pose(50.0)
    for deg, expected_tilt in ((15.0, 35.0), (30.0, 20.0), (90.0, 0.0)):
        S = steeper_approach(T, deg)
        assert np.allclose(S[:3, 3], T[:3, 3]) and np.allclose(S[:3, 0], T[:3, 0])  # same fingertips
        assert np.isclose(np.degrees(np.arccos(-S[2, 2])), expected_tilt, atol=1e-6)
        assert np.allclose(S[:3, :3].T @ S[:3, :3], np.eye(3))
