import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, check_depth, check_rigid, check_rigid_batch, invert, look_at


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
