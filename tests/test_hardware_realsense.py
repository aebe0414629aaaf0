"""RealSense driver against pyrealsense2's software device."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics
from nbv_mj.hardware import CameraConfig, CameraTimeout
from nbv_mj.testing.hardware_peers import SoftwareDepthCamera, realsense_unavailable, time_limit

RS_SKIP = realsense_unavailable()
needs_rs = pytest.mark.skipif(RS_SKIP is not None, reason=RS_SKIP or "")


@pytest.fixture(autouse=True)
def _bounded() -> Iterator[None]:
    with time_limit(30):
        yield


# -- software device ----------------------------------------------------------------------------


def started(cam: SoftwareDepthCamera, cfg: CameraConfig | None = None):
    """A started RealSenseCamera on the software device (the first frame arrives from a timer)."""
    from nbv_mj.hardware.realsense import RealSenseCamera

    camera = RealSenseCamera(cam.device, cfg or CameraConfig(width=cam.width, height=cam.height))
    threading.Timer(0.05, cam.inject, (0.5,)).start()
    return camera.start()


@needs_rs
def test_depth_in_metres_with_the_device_scale() -> None:
    cam = SoftwareDepthCamera(width=64, height=48, depth_units=0.0001)  # 0.1 mm units, like a D405
    with started(cam) as camera:
        assert camera.depth_scale == pytest.approx(1e-4)
        depth = np.linspace(0.2, 1.2, 64 * 48).reshape(48, 64)
        depth[0, 0], depth[0, 1] = 0.05, 1.6  # outside [near, far]: no measurement
        cam.inject(depth)
        frame = camera.next_frame(1.0)
        assert frame.depth.dtype == np.float32
        expected = depth.copy()
        expected[0, :2] = 0.0
        np.testing.assert_allclose(frame.depth, expected, atol=1e-4)


@needs_rs
def test_intrinsics_and_timestamps_from_the_stream() -> None:
    cam = SoftwareDepthCamera(width=64, height=48, fx=52.0, fy=53.0, ppx=30.5, ppy=22.0)
    with started(cam, CameraConfig(width=64, height=48, near=0.2, far=1.0)) as camera:
        assert camera.intrinsics == Intrinsics(64, 48, 52.0, 53.0, 30.5, 22.0, 0.2, 1.0)
        stamp = time.time() - 0.04  # exposure 40 ms before arrival
        cam.inject(0.5, stamp=stamp)
        frame = camera.next_frame(1.0)
        assert frame.stamp == pytest.approx(stamp, abs=1e-3)
        assert frame.intrinsics == camera.intrinsics


@needs_rs
def test_only_new_frames_and_the_newest_one() -> None:
    cam = SoftwareDepthCamera()
    with started(cam) as camera:
        for d in (0.3, 0.4, 0.6):
            cam.inject(d)
        np.testing.assert_allclose(camera.next_frame(1.0).depth, 0.6, atol=1e-3)  # older ones skipped
        t0 = time.monotonic()
        with pytest.raises(CameraTimeout, match="no new depth frame within 0.20 s"):
            camera.next_frame(0.2)  # the same frame is never returned twice
        assert 0.15 < time.monotonic() - t0 < 1.5
        assert camera.frame_age() > 0.15


@needs_rs
def test_a_camera_that_sends_nothing_times_out() -> None:
    from nbv_mj.hardware.realsense import RealSenseCamera

    cam = SoftwareDepthCamera()
    camera = RealSenseCamera(cam.device, CameraConfig(width=64, height=48, first_frame_timeout=0.3))
    with pytest.raises(CameraTimeout, match="sent no depth frame"):
        camera.start()
    camera.close()


@needs_rs
def test_stream_without_depth_scale_or_mode_is_refused() -> None:
    from nbv_mj.hardware.realsense import RealSenseCamera

    with pytest.raises(InputError, match="no depth scale"):
        RealSenseCamera(SoftwareDepthCamera(depth_units=None).device, CameraConfig(width=64, height=48))
    with pytest.raises(InputError, match="available: 64x48@30"):
        RealSenseCamera(SoftwareDepthCamera().device, CameraConfig(width=640, height=480))


@needs_rs
def test_distorted_stream_is_refused() -> None:
    import pyrealsense2 as rs

    from nbv_mj.hardware.realsense import intrinsics_from_rs

    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = 64, 48, 50.0, 50.0, 31.5, 23.5
    intr.model, intr.coeffs = rs.distortion.brown_conrady, [0.1, -0.05, 0.0, 0.0, 0.0]
    with pytest.raises(InputError, match="pinhole"):
        intrinsics_from_rs(intr, 0.1, 1.5)


@needs_rs
def test_decimation_and_smoothing_filters() -> None:
    cam = SoftwareDepthCamera(width=64, height=48, fx=50.0, fy=50.0)
    cfg = CameraConfig(width=64, height=48, decimation=2, spatial_filter=True, temporal_filter=True)
    with started(cam, cfg) as camera:
        assert (camera.intrinsics.width, camera.intrinsics.height) == (32, 24)
        assert camera.intrinsics.fx == pytest.approx(25.0)
        for _ in range(3):
            cam.inject(0.7)
        frame = camera.next_frame(1.0)
        assert frame.depth.shape == (24, 32)
        np.testing.assert_allclose(frame.depth, 0.7, atol=2e-3)
