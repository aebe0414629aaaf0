"""``FrankaRobot``: the robot interface on a real Franka with a wrist RealSense.

Frames: ``base`` is the arm's base (libfranka's O frame); the flange pose comes from franky,
the camera pose is ``T_base_flange @ T_flange_cam`` (hand-eye file) and the TCP is Franka's
end-effector frame turned into nbv_mj's convention (``HardwareConfig.T_ee_tcp``). The robot
clock is the host's ``time.time()``, the clock of RealSense global timestamps.

Every motion goes through the safety checks of ``nbv_mj.hardware.safety`` and a guard that
stops the arm on any exception, Ctrl-C (mapped to ``Interrupted``) or lost camera frames
(``CameraTimeout``), raising a ``SafetyStop`` that the runner records as ``aborted``.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics
from nbv_mj.hardware.calibration import HandEyeCalibration, load_hand_eye
from nbv_mj.hardware.config import HardwareConfig
from nbv_mj.hardware.errors import CameraTimeout, HardwareError, Interrupted, SafetyStop, UnsafeCommand
from nbv_mj.hardware.franka import FrankaArm
from nbv_mj.hardware.realsense import RealSenseCamera, find_device
from nbv_mj.hardware.safety import (
    check_camera_resolution,
    check_joint_waypoints,
    check_twist,
    interpolate_waypoints,
    limit_camera_twist,
)
from nbv_mj.hardware.sync import PoseBuffer
from nbv_mj.robot import panda
from nbv_mj.robot.interface import DepthFrame, JointState, Robot

log = logging.getLogger(__name__)

POSE_BUFFER_SECONDS = 2.0
WAIT_STEP = 0.005  # s between watchdog checks while a motion runs
BOX_TOLERANCE = 1e-9  # m: a path sample on a safety box's face, up to rounding, is inside


class FrankaRobot(Robot):
    """A Franka arm, its Franka Hand and a wrist RealSense behind the ``Robot`` interface.

    Build it with ``make_franka_robot``. Use it as a context manager: on exit the arm is
    stopped, the pose sampler and the camera are shut down, and SIGTERM is mapped to
    ``Interrupted`` while inside.
    """

    def __init__(self, arm: FrankaArm, camera: RealSenseCamera, calibration: HandEyeCalibration,
                 config: HardwareConfig, input_fn: Callable[[str], str] = input) -> None:
        self.cfg = config
        self._arm = arm
        self._camera = camera
        self._T_flange_cam = calibration.T_flange_cam
        self._input = input_fn
        self._poses = PoseBuffer(capacity=max(2, int(POSE_BUFFER_SECONDS * config.pose_rate)))
        self._sampler_error: str | None = None
        self._closing = threading.Event()
        self._previous_sigterm: object = None
        self.require_confirmation()
        self._sample_once()
        self._sampler = threading.Thread(target=self._sample_loop, name="franka-pose-sampler", daemon=True)
        self._sampler.start()

    @property
    def dry_run(self) -> bool:
        return self.cfg.dry_run

    # -- pose sampling ----------------------------------------------------------------------

    def _sample_once(self) -> None:
        s = self._arm.state()
        self._poses.add(s.stamp, s.T_base_flange)

    def _sample_loop(self) -> None:
        period = 1.0 / self.cfg.pose_rate
        while not self._closing.wait(period):
            try:
                self._sample_once()
            except Exception as e:  # the arm is gone: every later call reports it
                self._sampler_error = f"{type(e).__name__}: {e}"
                log.error("arm state stream lost: %s", self._sampler_error)
                return

    def _check_health(self) -> None:
        if self._sampler_error is not None:
            raise SafetyStop(f"lost the arm's state stream ({self._sampler_error})")

    # -- safety guard -----------------------------------------------------------------------

    @contextlib.contextmanager
    def guard(self, what: str) -> Iterator[None]:
        """Stop the arm if the block raises; re-raise as ``SafetyStop`` (``Interrupted`` on Ctrl-C).

        Input errors stay ``InputError`` (the command was refused; the arm is stopped anyway).
        The runner wraps each episode in it so that perception and planning are covered too.
        """
        try:
            yield
        except SafetyStop as e:
            self._emergency_stop(f"{what}: {e.reason}")
            raise
        except InputError:
            self.stop()
            raise
        except KeyboardInterrupt as e:
            self._emergency_stop(f"{what}: interrupted by Ctrl-C")
            raise Interrupted(f"{what}: interrupted by Ctrl-C") from e
        except Exception as e:
            reason = f"{what}: {type(e).__name__}: {e}"
            self._emergency_stop(reason)
            raise SafetyStop(reason) from e

    def _emergency_stop(self, reason: str) -> None:
        log.error("stopping the arm: %s", reason)
        self.stop()

    def _wait(self, seconds: float, moving: bool) -> None:
        """Sleep ``seconds`` while watching the arm, the pose stream and the camera."""
        deadline = time.monotonic() + seconds
        while True:
            self._check_health()
            if moving:
                self._arm.poll()  # raises what the motion raised
            age = self._camera.frame_age()
            if age > self.cfg.safety.frame_timeout:
                raise CameraTimeout(f"no depth frame for {age:.2f} s (limit {self.cfg.safety.frame_timeout:.2f} s)")
            left = deadline - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(WAIT_STEP, left))

    def require_confirmation(self) -> None:
        """Ask the operator again before the next motion (call at the start of each episode)."""
        self._confirmed = self.cfg.dry_run or not self.cfg.confirm_motion

    def _confirm(self, what: str) -> None:
        if self._confirmed:
            return
        prompt = (f"[nbv_mj] about to {what} on the arm at {self.cfg.host}. "
                  "Type 'y' and Enter to allow motion, anything else aborts: ")
        try:
            answer = self._input(prompt)
        except EOFError as e:
            raise Interrupted("no operator at the terminal to confirm the motion (stdin closed); "
                              "run interactively or disable confirm_motion") from e
        if answer.strip().lower() not in ("y", "yes"):
            raise Interrupted(f"operator declined to {what}")
        self._confirmed = True

    # -- Robot interface: state -------------------------------------------------------------

    def time(self) -> float:
        return time.time()

    def joint_state(self) -> JointState:
        self._check_health()
        s = self._arm.state()
        return JointState(s.q, s.dq, s.stamp)

    def camera_pose(self) -> np.ndarray:
        self._check_health()
        return self._arm.state().T_base_flange @ self._T_flange_cam

    def tcp_pose(self) -> np.ndarray:
        self._check_health()
        return self._arm.state().T_base_ee @ self.cfg.T_ee_tcp

    def intrinsics(self) -> Intrinsics:
        return self._camera.intrinsics

    def depth_frame(self) -> DepthFrame:
        """The newest depth frame, posed by the arm pose interpolated at its timestamp."""
        with self.guard("depth frame"):
            self._check_health()
            frame = self._camera.next_frame(self.cfg.safety.frame_timeout)
            # a pose after the frame, if the sampler brings one within the gap; at() then
            # interpolates, or refuses a stalled stream
            self._poses.wait_for(frame.stamp, self.cfg.camera.max_pose_gap)
            T_base_flange = self._poses.at(frame.stamp, self.cfg.camera.max_pose_gap)
            return DepthFrame(frame.depth, frame.intrinsics, T_base_flange @ self._T_flange_cam, frame.stamp)

    def gripper_width(self) -> float:
        """Current opening of the fingers in metres."""
        return self._arm.gripper_width

    # -- Robot interface: motion ------------------------------------------------------------

    def command_camera_twist(self, twist: np.ndarray, duration: float) -> None:
        """Move the camera with ``twist`` (base frame) for ``duration`` s, within the safety limits.

        The twist is scaled (never reversed) to the speed limits and so that the camera and the
        TCP stay in their boxes; franky ramps to it within the acceleration limits. The call
        returns after ``duration``; the motion keeps its velocity until the next command
        replaces it seamlessly, or decelerates to rest if none comes, so a stalled policy
        stops the arm.
        """
        with self.guard("camera twist"):
            twist, duration = check_twist(twist, duration)
            self._check_health()
            s = self._arm.state()
            limited = limit_camera_twist(twist, duration, s.T_base_flange @ self._T_flange_cam, s.T_base_ee,
                                         s.T_base_ee @ self.cfg.T_ee_tcp, self.cfg.safety)
            if limited.reasons:
                log.warning("camera twist scaled by %.3f (%s)", limited.scale, ", ".join(limited.reasons))
            if self.dry_run:
                log.info("dry run: camera twist %s for %.3f s (end-effector twist %s) not sent",
                         np.round(limited.camera, 4).tolist(), duration, np.round(limited.ee, 4).tolist())
                self._wait(duration, moving=False)
                return
            self._confirm("move the camera")
            self._arm.send_ee_twist(limited.ee, hold=duration)
            self._wait(duration, moving=True)

    def _check_path(self, q_start: np.ndarray, waypoints: np.ndarray, T_flange_ee: np.ndarray) -> None:
        """Reject a joint path on which the TCP or the camera leaves its box (franky FK)."""
        path = interpolate_waypoints(q_start, waypoints)[1:]
        flanges = self._arm.flange_poses(path)
        checks = (("TCP", "tcp_box", T_flange_ee @ self.cfg.T_ee_tcp),
                  ("camera", "camera_box", self._T_flange_cam))
        for name, box_name, T_flange_x in checks:
            box = getattr(self.cfg.safety, box_name)
            points = (flanges @ T_flange_x)[:, :3, 3]
            outside = [k for k, p in enumerate(points) if not box.contains(p, margin=BOX_TOLERANCE)]
            if outside:
                p = points[outside[0]]
                raise UnsafeCommand(
                    f"the joint trajectory takes the {name} to {np.round(p, 3).tolist()}, outside "
                    f"safety.{box_name} {list(box.lower)}..{list(box.upper)} (path sample {outside[0] + 1} "
                    f"of {len(points)}); no motion was sent"
                )

    def execute_joint_trajectory(self, waypoints: np.ndarray, speed_scale: float = 1.0,
                                 duration: float | None = None, hold: float | None = None) -> None:
        """Move through (M, 7) waypoints with franky's time-optimal profile at scaled limits.

        ``speed_scale`` (as in SimRobot) further scales the safety's joint dynamics factors;
        ``duration`` makes the motion last at least that long (franky's minimum time of the last
        waypoint) and ``hold`` keeps the last waypoint that long before settling.
        """
        with self.guard("joint trajectory"):
            if not 0 < speed_scale <= 1:
                raise InputError(f"speed_scale must be in (0, 1], got {speed_scale}")
            q = check_joint_waypoints(waypoints, *self.cfg.joint_limits)
            self._check_health()
            s = self._arm.state()
            self._check_path(s.q, q, s.T_flange_ee)
            if self.dry_run:
                log.info("dry run: joint trajectory of %d waypoints to %s not sent", len(q),
                         np.round(q[-1], 4).tolist())
                return
            self._confirm(f"run a joint trajectory of {len(q)} waypoints")
            # A joint motion cannot take over from a running velocity motion: come to rest first.
            self._arm.stop(self.cfg.safety.stop_timeout)
            sc = self.cfg.safety
            self._arm.send_joint_waypoints(q, sc.joint_velocity_scale * speed_scale,
                                           sc.joint_accel_scale * speed_scale, sc.joint_jerk_scale * speed_scale,
                                           minimum_time=duration, hold=hold or 0.0)
            deadline = time.monotonic() + sc.motion_timeout
            while self._arm.poll():
                if time.monotonic() > deadline:
                    raise SafetyStop(f"joint trajectory did not finish within safety.motion_timeout = "
                                     f"{sc.motion_timeout:.0f} s")
                self._wait(WAIT_STEP, moving=True)
            self._arm.wait_idle(sc.stop_timeout)
            self._settle(q[-1])

    def _settle(self, target: np.ndarray) -> None:
        """Wait until the joints are within the settle tolerance of the last waypoint."""
        sc = self.cfg.safety
        deadline = time.monotonic() + sc.settle_timeout
        while True:
            error = float(np.abs(self._arm.state().q - target).max())
            if error <= sc.settle_tolerance:
                return
            if time.monotonic() > deadline:
                log.warning("joint trajectory ended %.4f rad from its last waypoint (tolerance %.4f)",
                            error, sc.settle_tolerance)
                return
            self._wait(0.01, moving=False)

    def open_gripper(self, width: float = panda.MAX_WIDTH) -> None:
        gc = self.cfg.gripper
        with self.guard("open gripper"):
            max_width = self._arm.gripper_max_width
            if not (np.isfinite(width) and 0 < width <= max_width + 1e-3):
                raise InputError(f"gripper width must be in (0, {max_width:.3f}] m, got {width}")
            if self.dry_run:
                log.info("dry run: open gripper to %.3f m not sent", width)
                return
            self._confirm(f"open the gripper to {width:.3f} m")
            if not self._arm.gripper_move(min(width, max_width), gc.speed, gc.timeout):
                raise SafetyStop(f"the gripper could not open to {width:.3f} m")

    def grasp(self, force: float = 20.0) -> float:
        gc = self.cfg.gripper
        with self.guard("grasp"):
            if not (np.isfinite(force) and 0 < force <= gc.max_force):
                raise InputError(f"grasp force must be in (0, {gc.max_force:.0f}] N, got {force}")
            if self.dry_run:
                log.info("dry run: grasp with %.1f N not sent", force)
                return self._arm.gripper_width
            self._confirm(f"close the gripper with {force:.0f} N")
            held = self._arm.gripper_grasp(gc.grasp_width, gc.grasp_speed, force, gc.epsilon_inner,
                                           gc.epsilon_outer, gc.timeout)
            width = self._arm.gripper_width
            log.info("grasp finished at %.4f m (within tolerance: %s)", width, held)
            return width

    def wait_idle(self, timeout: float = 5.0) -> bool:
        """Wait until the last camera motion has run out and the arm rests; True if it did."""
        with self.guard("waiting for the arm to rest"):
            return self.dry_run or self._arm.wait_idle(timeout)

    def stop(self) -> None:
        """Zero-velocity stop; never raises (a lost connection is logged: the arm stops by itself)."""
        if self.dry_run:
            return
        self._arm.stop(self.cfg.safety.stop_timeout)

    def recover(self) -> bool:
        """Clear a reflex error with franky's automatic recovery (between episodes)."""
        ok = self._arm.recover()
        log.info("error recovery %s", "succeeded" if ok else "failed")
        return ok

    # -- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the arm, the pose sampler and the camera; safe to call twice."""
        if self._closing.is_set():
            return
        self.stop()
        self._closing.set()
        self._sampler.join(timeout=1.0)
        self._camera.close()
        self._arm.close()

    def __enter__(self) -> FrankaRobot:
        if threading.current_thread() is threading.main_thread():
            def on_sigterm(signum: int, frame: object) -> None:
                raise Interrupted("terminated by SIGTERM")

            self._previous_sigterm = signal.signal(signal.SIGTERM, on_sigterm)
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc is not None:
            log.error("leaving the robot context on %s: %s", getattr(exc_type, "__name__", exc_type), exc)
        try:
            self.close()
        finally:
            if self._previous_sigterm is not None:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
                self._previous_sigterm = None


def make_franka_robot(config: HardwareConfig, camera_device: object | None = None,
                      input_fn: Callable[[str], str] = input) -> FrankaRobot:
    """Check the inputs, connect the arm, gripper and camera, and return a ready FrankaRobot.

    Every check runs before any motion: the calibration file (exists, rigid, not an example),
    the FCI host (reachable within ``safety.connect_timeout``), pending arm errors (cleared by
    automatic recovery), the camera (depth scale, mode, serial matching the calibration, first
    frame) and the depth resolution against the policy's ``ig_downsample``.

    Args:
        config: The hardware configuration.
        camera_device: A pyrealsense2 device to use instead of looking one up (tests pass a
            software device).
        input_fn: Reads the operator's confirmation (``input`` by default).
    """
    calibration = load_hand_eye(config.calibration, allow_example=config.allow_example_calibration)
    arm = FrankaArm.connect(config.host, timeout=config.safety.connect_timeout, realtime=config.realtime)
    camera: RealSenseCamera | None = None
    try:
        if arm.has_errors:
            log.warning("the arm reports errors from before; running automatic recovery")
            if not arm.recover():
                raise HardwareError("the arm has errors that automatic recovery cannot clear; check Desk")
        arm.set_limits(config.safety)
        device = camera_device if camera_device is not None else find_device(config.camera.serial)
        camera = RealSenseCamera(device, config.camera)
        if calibration.camera_serial is not None and camera.serial != calibration.camera_serial:
            raise InputError(f"the calibration {calibration.path} is for camera {calibration.camera_serial}, "
                             f"but camera {camera.serial} is connected; recalibrate or connect the right camera")
        camera.start()
        if config.ig_downsample is not None:
            check_camera_resolution(camera.intrinsics, config.ig_downsample)
        robot = FrankaRobot(arm, camera, calibration, config, input_fn)
    except BaseException:
        if camera is not None:
            camera.close()
        arm.close()
        raise
    log.info("Franka at %s ready (%s)", config.host, "dry run: no motion will be sent" if config.dry_run else "live")
    return robot
