"""The camera's differential IK stays feasible at the joint bounds and holds still when it is not.

Trial 291 of ``nbv-mj run --policy nbv --scene packed --seed 77`` died with daqp's "no solution":
the open right finger sat 1 um past its 4 cm bound, mink's ``ConfigurationLimit`` asked it to
step back while the finger's freezing held it still. The first test rebuilds that state.
"""

import mink
import numpy as np
import pytest

from nbv_mj.robot import diff_ik, panda
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.simulation import Simulation

TWIST = np.array([-0.03, -0.03, -0.01, 0.09, -0.09, 0.05])  # about the twist of trial 291's last tick
DT = 0.034


@pytest.fixture
def robot():
    r = SimRobot(Simulation(Scene("yaml", 0, "test", (), tuple(panda.HOME)), {}))
    yield r
    r.camera.close()


def _finger_past_its_bound(robot: SimRobot) -> np.ndarray:
    q = robot.data.qpos.copy()
    joint = robot.model.joint("right_finger_joint")
    q[robot.model.jnt_qposadr[joint.id]] = joint.range[1] + 1.1e-6
    return q


def test_a_finger_a_hair_past_its_bound_leaves_the_qp_feasible(robot):
    ik = robot.diff_ik
    q = _finger_past_its_bound(robot)
    v = ik.joint_velocities(q, TWIST, DT)
    assert ik.infeasible_ticks == 0 and np.linalg.norm(v) > 0.01  # solved, and it moves
    # The cause: the whole-model position limit and the finger's freezing contradict each other.
    with pytest.raises(mink.NoSolutionFound):
        mink.solve_ik(ik.configuration, [ik.task, ik.posture], DT, "daqp", damping=1e-4,
                      limits=[mink.ConfigurationLimit(robot.model), *ik.limits[1:]], constraints=ik.constraints)


def test_an_arm_joint_past_its_bound_may_stay_but_not_go_farther(robot):
    q = robot.data.qpos.copy()
    q[robot._qpos_ids[3]] = panda.Q_MIN[3] - 1e-4  # joint 4 (the elbow) pressed past its lower bound
    twist = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    v = robot.diff_ik.joint_velocities(q, twist, DT)
    assert robot.diff_ik.infeasible_ticks == 0
    assert v[3] >= -1e-9


def test_no_solution_holds_still_for_the_tick(robot, monkeypatch, no_qp):
    monkeypatch.setattr(diff_ik, "mink", no_qp)
    q0 = robot.joint_state().position
    v = robot.diff_ik.joint_velocities(robot.data.qpos, TWIST, DT)
    assert np.all(v == 0.0) and robot.diff_ik.infeasible_ticks == 1
    robot.command_camera_twist(TWIST, 0.5)  # never raises; the arm stays where it was
    assert robot.diff_ik.infeasible_ticks == 16
    np.testing.assert_allclose(robot.joint_state().position, q0, atol=2e-3)
