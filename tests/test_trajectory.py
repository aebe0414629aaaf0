"""Joint paths timed by Ruckig: the Panda's velocity and acceleration limits, ending on target."""

import numpy as np

from nbv_mj.robot import panda
from nbv_mj.robot.trajectory import time_joint_path


def test_ruckig_path_respects_limits_and_ends_on_target():
    dt = 0.002
    start, goal = panda.HOME, panda.HOME + np.array([0.5, -0.3, 0.2, 0.4, -0.5, 0.3, 0.8])
    path = time_joint_path(np.vstack([start, goal]), panda.V_MAX, panda.A_MAX, panda.J_MAX, dt)
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal, atol=1e-9)
    vel = np.diff(path, axis=0) / dt
    assert np.all(np.abs(vel) <= panda.V_MAX * 1.01)
    acc = np.diff(vel, axis=0) / dt
    assert np.all(np.abs(acc) <= panda.A_MAX * 1.05)
