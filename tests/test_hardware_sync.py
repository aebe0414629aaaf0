"""The frame-time pose buffer: arm poses interpolated at a camera frame's time, and frames it
cannot place refused."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nbv_mj.geometry import make_pose, rotation_angle
from nbv_mj.hardware import SafetyStop
from nbv_mj.hardware.sync import PoseBuffer, interpolate_pose


def test_pose_buffer_interpolates_at_the_frame_time() -> None:
    buf = PoseBuffer()
    T0 = make_pose(np.eye(3), [0.0, 0.0, 0.0])
    T1 = make_pose(Rotation.from_euler("z", 0.2).as_matrix(), [0.1, 0.0, 0.0])
    buf.add(10.00, T0)
    buf.add(10.01, T1)
    mid = buf.at(10.0025, max_gap=0.05)
    np.testing.assert_allclose(mid[:3, 3], [0.025, 0.0, 0.0], atol=1e-12)
    assert rotation_angle(np.eye(3), mid[:3, :3]) == pytest.approx(0.05, abs=1e-9)
    np.testing.assert_allclose(buf.at(10.03, max_gap=0.05), T1)  # just past the newest: nearest
    np.testing.assert_allclose(interpolate_pose(T0, T1, 1.0), T1, atol=1e-12)


def test_pose_buffer_refuses_frames_it_cannot_place() -> None:
    buf = PoseBuffer()
    with pytest.raises(SafetyStop, match="no arm pose has been sampled"):
        buf.at(1.0, 0.05)
    buf.add(10.0, np.eye(4))
    buf.add(10.01, np.eye(4))
    buf.add(9.0, np.eye(4) * 2)  # out of order: dropped
    assert len(buf) == 2
    with pytest.raises(SafetyStop, match="camera clock"):
        buf.at(12.0, 0.05)  # frame far newer than any pose: stalled sampler or wrong clock
    with pytest.raises(SafetyStop, match="nearest"):
        buf.at(9.5, 0.05)
    buf.add(11.0, np.eye(4))  # a 1 s hole in the stream is not interpolated across
    with pytest.raises(SafetyStop, match="nearest 490 ms"):
        buf.at(10.5, 0.05)


def test_a_frame_newer_than_every_pose_waits_for_the_next_sample() -> None:
    import threading

    buf = PoseBuffer()
    buf.add(10.0, make_pose(np.eye(3), [0.0, 0.0, 0.0]))
    assert not buf.wait_for(10.02, timeout=0.01)  # none comes: the caller's at() decides
    late = threading.Timer(0.02, buf.add, args=(10.04, make_pose(np.eye(3), [0.04, 0.0, 0.0])))
    late.start()
    assert buf.wait_for(10.02, timeout=2.0)  # the sampler's next sample, from another thread
    late.join()
    np.testing.assert_allclose(buf.at(10.02, max_gap=0.05)[:3, 3], [0.02, 0.0, 0.0], atol=1e-12)
    assert buf.wait_for(10.04, timeout=0.0)  # already there: no wait
