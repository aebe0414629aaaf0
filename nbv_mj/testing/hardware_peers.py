"""Real peers on this machine for testing the driver without hardware.

``FrankySim`` runs franky-sim's MuJoCo server (the libfranka wire protocol on loopback) in a
subprocess; ``SoftwareDepthCamera`` is a pyrealsense2 software device whose depth frames the
caller injects; ``time_limit`` bounds a test.
"""

from __future__ import annotations

import contextlib
import faulthandler
import importlib.util
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator

import numpy as np

from nbv_mj.hardware.franka import GRIPPER_PORT, ROBOT_PORT


def franky_sim_unavailable() -> str | None:
    """Why franky-sim cannot run here, or None if it can."""
    for module in ("franky", "franky_sim", "mujoco"):
        if importlib.util.find_spec(module) is None:
            return f"{module} is not installed (pip install franky-control franky-sim)"
    return None


def realsense_unavailable() -> str | None:
    """Why pyrealsense2 cannot be imported here, or None if it can."""
    try:
        import pyrealsense2  # noqa: F401
    except ImportError as e:
        return f"pyrealsense2 cannot be imported: {e}"
    return None


def _ports_free(host: str) -> bool:
    for port in (ROBOT_PORT, GRIPPER_PORT):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
            except OSError:
                return False
    return True


def free_loopback_host() -> str:
    """A 127.0.0.x address whose FCI ports are free, so parallel test workers do not collide."""
    candidates = [f"127.0.0.{i}" for i in range(2, 255)]
    random.shuffle(candidates)
    for host in candidates:
        if _ports_free(host):
            return host
    raise RuntimeError("no loopback address with free ports 1337/1338")


class FrankySim:
    """franky-sim's MuJoCo server in a subprocess on a free loopback address.

    Use as a context manager; it is ready (port open) on entry and stopped by PID with SIGTERM
    (SIGKILL after a grace period) on exit. ``kill()`` ends it abruptly, as a lost arm would.
    """

    def __init__(self, host: str | None = None, ready_timeout: float = 30.0) -> None:
        self.host = host
        self.ready_timeout = ready_timeout
        self.proc: subprocess.Popen | None = None
        self.output: deque[str] = deque(maxlen=50)  # the server's last lines, for error messages

    def start(self) -> FrankySim:
        for _ in range(3):  # another worker may grab the address between the check and the bind
            host = self.host or free_loopback_host()
            env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONUNBUFFERED="1")
            # --simulator mujoco: the default 'auto' tries genesis first and fails without it.
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "franky_sim.run_server", "--simulator", "mujoco", "--hostname", host],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                start_new_session=True, text=True,
            )
            if self._wait_ready():
                self.host = host
                return self
            self.stop()
        raise RuntimeError(f"franky-sim did not become ready within {self.ready_timeout} s; its output:\n"
                           + "".join(self.output))

    def _wait_ready(self) -> bool:
        # The port is bound before the simulation starts; only the server's "Connect to" line
        # means its loop is running (a client connecting earlier times out).
        ready = threading.Event()

        def drain(stream: object) -> None:
            for line in stream:
                self.output.append(line)
                if line.startswith("Connect to the server"):
                    ready.set()

        threading.Thread(target=drain, args=(self.proc.stdout,), daemon=True).start()
        deadline = time.monotonic() + self.ready_timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            if ready.wait(0.1):
                return True
        return False

    def kill(self) -> None:
        """SIGKILL the server (a crashed or unplugged arm)."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self) -> None:
        """SIGTERM by PID (SIGINT is ignored in the background), SIGKILL if it lingers."""
        if self.proc is None or self.proc.poll() is not None:
            return
        os.kill(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.kill()

    def __enter__(self) -> FrankySim:
        running = self.proc is not None and self.proc.poll() is None
        return self if running else self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class SoftwareDepthCamera:
    """A pyrealsense2 software device with one z16 depth stream that the caller feeds.

    Args:
        width, height, fps, fx, fy, ppx, ppy: The stream profile and its intrinsics.
        depth_units: Metres per unit, exposed as the sensor's depth_units option; None leaves
            the option out (a stream with no depth scale).
    """

    def __init__(self, width: int = 64, height: int = 48, fps: int = 30, fx: float = 50.0, fy: float = 50.0,
                 ppx: float | None = None, ppy: float | None = None, depth_units: float | None = 0.001,
                 serial: str = "000000000000") -> None:
        import pyrealsense2 as rs

        self._rs = rs
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.sensor = self.device.add_sensor("Stereo Module")
        intr = rs.intrinsics()
        intr.width, intr.height, intr.fx, intr.fy = width, height, fx, fy
        intr.ppx = (width - 1) / 2 if ppx is None else ppx
        intr.ppy = (height - 1) / 2 if ppy is None else ppy
        intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
        stream = rs.video_stream()
        stream.type, stream.uid, stream.index = rs.stream.depth, 0, 0
        stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = width, height, fps, 2, rs.format.z16
        stream.intrinsics = intr
        self.profile = self.sensor.add_video_stream(stream, True).as_video_stream_profile()
        self.depth_units = depth_units
        if depth_units is not None:
            self.sensor.add_read_only_option(rs.option.depth_units, depth_units)
        self.width, self.height = width, height
        self._number = 0
        self._feeder: threading.Thread | None = None
        self._feeding = threading.Event()

    def inject(self, depth_m: float | np.ndarray, stamp: float | None = None) -> None:
        """Send one frame: depth in metres (scalar or (H, W)), stamped ``stamp`` (host s, default now)."""
        rs = self._rs
        units = self.depth_units or 0.001
        raw = np.broadcast_to(np.asarray(depth_m, dtype=np.float64) / units, (self.height, self.width))
        frame = rs.software_video_frame()
        frame.pixels = np.ascontiguousarray(np.round(raw).astype(np.uint16))
        frame.bpp, frame.stride = 2, 2 * self.width
        frame.timestamp = (time.time() if stamp is None else stamp) * 1000.0
        frame.domain = rs.timestamp_domain.system_time
        frame.frame_number = self._number
        frame.profile = self.profile
        if self.depth_units is not None:
            frame.depth_units = self.depth_units
        self._number += 1
        self.sensor.on_video_frame(frame)

    @contextlib.contextmanager
    def feeding(self, depth_m: float = 0.5, rate: float = 30.0) -> Iterator[None]:
        """Inject frames from a background thread at ``rate`` Hz while the block runs."""
        self._feeding.set()

        def loop() -> None:
            while self._feeding.is_set():
                self.inject(depth_m)
                time.sleep(1.0 / rate)

        self._feeder = threading.Thread(target=loop, daemon=True)
        self._feeder.start()
        try:
            yield
        finally:
            self.pause()

    def pause(self) -> None:
        """Stop the background feeder (the camera goes silent)."""
        self._feeding.clear()
        if self._feeder is not None:
            self._feeder.join(timeout=2)
            self._feeder = None


@contextlib.contextmanager
def time_limit(seconds: float, grace: float = 15.0) -> Iterator[None]:
    """Fail the block with TimeoutError after ``seconds``; kill the process if even that hangs.

    SIGALRM interrupts Python code (main thread only); a call stuck in C++ never returns to
    the interpreter, so faulthandler dumps the stacks and exits ``grace`` seconds later.
    """
    use_alarm = threading.current_thread() is threading.main_thread()

    def on_alarm(signum: int, frame: object) -> None:
        raise TimeoutError(f"test exceeded its {seconds:.0f} s time limit")

    faulthandler.dump_traceback_later(seconds + grace, exit=True)
    previous = signal.signal(signal.SIGALRM, on_alarm) if use_alarm else None
    if use_alarm:
        signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        faulthandler.cancel_dump_traceback_later()
