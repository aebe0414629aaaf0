"""Errors of the hardware driver, so the runner can tell a setup failure from an aborted episode.

``HardwareError`` is raised before any motion when the arm or camera cannot be used.
``SafetyStop`` and its subclasses mean the arm was brought to a zero-velocity stop (or was
never moved) for a safety reason: the runner records such an episode as ``aborted``.
"""

from __future__ import annotations

from nbv_mj.errors import NbvError


class HardwareError(NbvError):
    """The robot, gripper or camera cannot be reached or reported a failure."""


class SafetyStop(HardwareError):
    """The arm was stopped for ``reason``; the episode's outcome is ``aborted``."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Interrupted(SafetyStop):
    """The operator stopped the run (Ctrl-C, SIGTERM, or declined a motion): end the run."""


class CameraTimeout(SafetyStop):
    """No new depth frame arrived within the frame timeout."""


class UnsafeCommand(SafetyStop):
    """A command was rejected by the safety checks before anything was sent to the arm."""
