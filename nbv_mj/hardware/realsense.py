"""RealSense depth stream through pyrealsense2: metres, intrinsics and host-clock timestamps.

The camera is driven at the sensor level (``sensor.open`` / ``sensor.start(callback)``) rather
than through ``rs.pipeline``, so a real D400 and a ``rs.software_device`` fed by the tests run
the same code. The callback keeps only the newest (filtered) frame and its arrival time; the
consumer waits for a frame newer than the last one it took, or times out.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, check_depth
from nbv_mj.hardware.config import CameraConfig
from nbv_mj.hardware.errors import CameraTimeout, HardwareError

log = logging.getLogger(__name__)

# Distortion coefficients above this are not a rectified depth stream: nbv_mj assumes pinhole.
MAX_DISTORTION = 1e-3


def import_realsense() -> ModuleType:
    """Import pyrealsense2, or explain how to install it."""
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise HardwareError(f"pyrealsense2 cannot be imported ({e}); install the hardware extra "
                            "(pip install -e '.[hardware]') and libusb-1.0 (apt-get install libusb-1.0-0)") from e
    return rs


@dataclass(frozen=True)
class CameraFrame:
    """A depth image in metres (0 = no measurement), its intrinsics and its host-clock time."""

    depth: np.ndarray
    intrinsics: Intrinsics
    stamp: float
    frame_number: int


def find_device(serial: str | None = None) -> object:
    """The connected RealSense with ``serial`` (or the only one connected)."""
    rs = import_realsense()
    devices = list(rs.context().query_devices())
    serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
    if not devices:
        raise HardwareError("no RealSense camera is connected; check the USB 3 cable and `rs-enumerate-devices`")
    if serial is None:
        if len(devices) > 1:
            raise InputError(f"several RealSense cameras are connected ({', '.join(serials)}); set camera.serial")
        return devices[0]
    if serial not in serials:
        raise HardwareError(f"RealSense {serial} is not connected; connected: {', '.join(serials)}")
    return devices[serials.index(serial)]


def device_serial(device: object) -> str | None:
    rs = import_realsense()
    info = rs.camera_info.serial_number
    return device.get_info(info) if device.supports(info) else None


def intrinsics_from_rs(intr: object, near: float, far: float) -> Intrinsics:
    """nbv_mj Intrinsics from an ``rs.intrinsics`` (pinhole only)."""
    coeffs = np.asarray(intr.coeffs, dtype=np.float64)
    if coeffs.size and np.abs(coeffs).max() > MAX_DISTORTION:
        raise InputError(f"the depth stream has lens distortion {coeffs.round(4).tolist()} ({intr.model}); "
                         "nbv_mj needs a rectified (pinhole) depth stream, as the D400 depth stream is")
    return Intrinsics(int(intr.width), int(intr.height), float(intr.fx), float(intr.fy),
                      float(intr.ppx), float(intr.ppy), near, far)


def depth_scale(sensor: object) -> float:
    """Metres per depth unit of ``sensor`` (its ``depth_units`` option); raise if it has none."""
    rs = import_realsense()
    if not sensor.supports(rs.option.depth_units):
        raise InputError(f"the depth sensor '{sensor.get_info(rs.camera_info.name)}' reports no depth scale "
                         "(option depth_units), so its values cannot be converted to metres; use a "
                         "RealSense depth camera or a recording that stores the depth units")
    scale = float(sensor.get_option(rs.option.depth_units))
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"the depth sensor reports depth scale {scale}; it must be a positive number of metres")
    return scale


def _depth_profiles(sensor: object) -> list:
    rs = import_realsense()
    return [p.as_video_stream_profile() for p in sensor.get_stream_profiles()
            if p.stream_type() == rs.stream.depth and p.format() == rs.format.z16]


class RealSenseCamera:
    """The depth stream of one RealSense device, converted to metres, newest frame only."""

    def __init__(self, device: object, cfg: CameraConfig = CameraConfig()) -> None:
        self._rs = rs = import_realsense()
        self.cfg = cfg
        self.serial = device_serial(device)
        sensors = [s for s in device.query_sensors() if _depth_profiles(s)]
        if not sensors:
            raise HardwareError("the RealSense device has no z16 depth stream")
        self._sensor = sensors[0]
        self.depth_scale = depth_scale(self._sensor)
        self._profile = self._select_profile(cfg)
        if self._sensor.supports(rs.option.global_time_enabled):
            # Host-clock timestamps, so frames can be matched to arm poses.
            self._sensor.set_option(rs.option.global_time_enabled, 1)
        self._filters = []
        if cfg.decimation > 1:
            dec = rs.decimation_filter()
            dec.set_option(rs.option.filter_magnitude, cfg.decimation)
            self._filters.append(dec)
        if cfg.spatial_filter:
            self._filters.append(rs.spatial_filter())
        if cfg.temporal_filter:
            self._filters.append(rs.temporal_filter())
        self._cond = threading.Condition()
        self._latest: tuple[object, float] | None = None  # (frame, host arrival time)
        self._count = 0
        self._taken = 0
        self._callback_error: str | None = None
        self._intrinsics: Intrinsics | None = None
        self._running = False
        self._warned_clock = False

    def _select_profile(self, cfg: CameraConfig) -> object:
        profiles = _depth_profiles(self._sensor)
        for p in profiles:
            if (p.width(), p.height(), p.fps()) == (cfg.width, cfg.height, cfg.fps):
                return p
        modes = sorted({f"{p.width()}x{p.height()}@{p.fps()}" for p in profiles})
        raise InputError(f"the camera has no z16 depth mode {cfg.width}x{cfg.height}@{cfg.fps}; "
                         f"available: {', '.join(modes)}")

    # -- lifecycle ------------------------------------------------------------------------

    def start(self) -> RealSenseCamera:
        """Start streaming and wait for the first frame, which fixes the intrinsics."""
        self._sensor.open(self._profile)
        self._sensor.start(self._on_frame)
        self._running = True
        try:
            first = self.next_frame(self.cfg.first_frame_timeout)
        except CameraTimeout as e:
            self.close()
            raise CameraTimeout(f"the camera started but sent no depth frame: {e.reason}") from e
        self._intrinsics = first.intrinsics
        log.info("RealSense %s streaming %s, depth scale %.6f m", self.serial, first.intrinsics, self.depth_scale)
        return self

    def close(self) -> None:
        """Stop streaming; safe to call twice."""
        if self._running:
            self._running = False
            for call in (self._sensor.stop, self._sensor.close):
                try:
                    call()
                except RuntimeError as e:
                    log.warning("stopping the RealSense sensor: %s", e)
        with self._cond:
            self._latest = None

    def __enter__(self) -> RealSenseCamera:
        return self if self._running else self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- frames ---------------------------------------------------------------------------

    def _on_frame(self, frame: object) -> None:
        arrival = time.time()
        try:
            for f in self._filters:
                frame = f.process(frame)
            frame.keep()
        except Exception as e:  # never let an exception into librealsense's thread
            with self._cond:
                self._callback_error = f"{type(e).__name__}: {e}"
                self._cond.notify_all()
            return
        with self._cond:
            self._latest = (frame, arrival)
            self._count += 1
            self._cond.notify_all()

    @property
    def intrinsics(self) -> Intrinsics:
        """Intrinsics of the (filtered) depth images; known once ``start`` returned."""
        if self._intrinsics is None:
            raise HardwareError("the camera is not started; call start() first")
        return self._intrinsics

    def frame_age(self) -> float:
        """Seconds since the newest frame arrived (inf before the first)."""
        with self._cond:
            return float("inf") if self._latest is None else time.time() - self._latest[1]

    def next_frame(self, timeout: float) -> CameraFrame:
        """The newest frame not returned before, waiting up to ``timeout`` seconds for one.

        A frame that arrived more than ``timeout`` ago counts as lost too, so a stream that
        stopped is noticed even if its last frame was never taken.

        Raises:
            CameraTimeout: No new frame arrived in time (cable, USB bandwidth, camera crash).
        """
        deadline = time.monotonic() + timeout

        def fresh() -> bool:
            return self._count > self._taken and time.time() - self._latest[1] <= timeout

        with self._cond:
            while not fresh() and self._callback_error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CameraTimeout(f"no new depth frame within {timeout:.2f} s")
                self._cond.wait(left)
            if self._callback_error is not None:
                raise CameraTimeout(f"the depth stream failed: {self._callback_error}")
            frame, arrival = self._latest
            self._taken = self._count
        return self._convert(frame, arrival)

    def _convert(self, frame: object, arrival: float) -> CameraFrame:
        rs = self._rs
        raw = np.asanyarray(frame.get_data())
        depth = raw.astype(np.float32) * np.float32(self.depth_scale)
        depth[(depth < self.cfg.near) | (depth > self.cfg.far)] = 0.0
        intr = intrinsics_from_rs(frame.get_profile().as_video_stream_profile().get_intrinsics(),
                                  self.cfg.near, self.cfg.far)
        if frame.get_frame_timestamp_domain() in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time):
            stamp = frame.get_timestamp() / 1000.0
        else:
            if not self._warned_clock:
                log.warning("RealSense timestamps are in the device clock; using arrival times instead "
                            "(enable global time for exposure-accurate poses)")
                self._warned_clock = True
            stamp = arrival
        return CameraFrame(check_depth(depth, intr), intr, stamp, int(frame.get_frame_number()))
