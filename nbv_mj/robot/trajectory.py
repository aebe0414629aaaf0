"""Time-optimal, jerk-limited joint motions with ruckig (rest-to-rest between waypoints)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import ruckig

from nbv_mj.errors import InputError


def time_joint_path(waypoints: npt.ArrayLike, velocity: npt.ArrayLike, acceleration: npt.ArrayLike,
                    jerk: npt.ArrayLike, dt: float, scale: float = 1.0) -> np.ndarray:
    """Sample a path through (M, n) waypoints at ``dt``; returns (T, n) positions ending at the
    last.

    Each segment starts and ends at rest, so the motion stops exactly on every waypoint (the free
    ruckig edition has no intermediate waypoints). ``scale`` in (0, 1] slows all limits down.
    """
    wps = np.asarray(waypoints, dtype=np.float64)
    if wps.ndim != 2 or wps.shape[0] < 2 or not np.all(np.isfinite(wps)):
        raise InputError(f"waypoints must be a finite (M >= 2, n) array, got shape {wps.shape}")
    if not 0 < scale <= 1:
        raise InputError(f"trajectory scale must be in (0, 1], got {scale}")
    n = wps.shape[1]
    samples = [wps[:1]]
    for a, b in zip(wps[:-1], wps[1:]):
        inp = ruckig.InputParameter(n)
        inp.current_position, inp.target_position = a.tolist(), b.tolist()
        inp.current_velocity = inp.current_acceleration = [0.0] * n
        inp.target_velocity = inp.target_acceleration = [0.0] * n
        inp.max_velocity = (np.asarray(velocity) * scale).tolist()
        inp.max_acceleration = (np.asarray(acceleration) * scale).tolist()
        inp.max_jerk = (np.asarray(jerk) * scale).tolist()
        traj = ruckig.Trajectory(n)
        result = ruckig.Ruckig(n).calculate(inp, traj)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise InputError(f"ruckig could not time the segment {a.round(3)} -> {b.round(3)}: "
                             f"{result}")
        steps = max(1, int(np.ceil(traj.duration / dt)))
        times = np.minimum(np.arange(1, steps + 1) * dt, traj.duration)
        samples.append(np.array([traj.at_time(t)[0] for t in times]))
    return np.concatenate(samples)
