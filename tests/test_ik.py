"""The pose IK (robot/ik.py, on the bare Panda of policies.loop.robot_only_ik): reaching poses and
views, reporting unreachable ones within the joint limits, and bad input."""

import mujoco
import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import invert, make_pose, rotation_angle
from nbv_mj.planning.views import ViewSphere
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.robot import panda


def _fk(model, q):
    data = mujoco.MjData(model)
    data.qpos[panda.arm_qpos_ids(model)] = q
    mujoco.mj_kinematics(model, data)
    site = model.site(panda.TCP_SITE).id
    return make_pose(data.site_xmat[site].reshape(3, 3), data.site_xpos[site])


def test_ik_reaches_poses_of_random_configurations():
    ik = robot_only_ik()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.clip(panda.HOME + rng.uniform(-0.5, 0.5, 7), panda.Q_MIN + 0.05, panda.Q_MAX - 0.05)
        T = _fk(ik.model, q)
        result = ik.solve(T, panda.HOME)
        assert result.reachable
        assert np.all(result.q >= panda.Q_MIN) and np.all(result.q <= panda.Q_MAX)
        assert np.allclose(_fk(ik.model, result.q)[:3, 3], T[:3, 3], atol=1e-3)


def test_ik_reports_unreachable_poses():
    ik = robot_only_ik()
    far = make_pose(np.eye(3), [2.0, 0.0, 0.5])  # beyond the Panda's 0.855 m reach
    result = ik.solve(far)
    assert not result.reachable
    assert result.position_error > 0.5


def test_ik_reaches_the_hemisphere_views_over_a_typical_box():
    ik = robot_only_ik()
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    views = ViewSphere.around([0.46, -0.04, 0.0], [0.54, 0.04, 0.12]).candidates()
    reachable = 0
    for T_cam in views:
        T_tcp = T_cam @ invert(T_tcp_cam)
        result = ik.solve(T_tcp, panda.HOME)
        assert np.all(result.q >= panda.Q_MIN) and np.all(result.q <= panda.Q_MAX)
        if result.reachable:
            reachable += 1
            T = _fk(ik.model, result.q)
            assert np.linalg.norm(T[:3, 3] - T_tcp[:3, 3]) <= 1e-3
            assert rotation_angle(T[:3, :3], T_tcp[:3, :3]) <= 1e-2
    # Two 30-degree views, in line with the robot (looking towards it and away from it), are
    # not reachable from home with the views' fixed image roll.
    assert reachable >= 14


def test_unreachable_answer_stays_within_the_joint_limits():
    result = robot_only_ik().solve(make_pose(np.eye(3), [0.0, 0.0, -0.6]))
    assert not result.reachable
    assert np.all(result.q >= panda.Q_MIN) and np.all(result.q <= panda.Q_MAX)


@pytest.mark.parametrize("seed", [np.zeros(6), np.full(7, np.nan)])
def test_ik_rejects_bad_seeds(seed):
    with pytest.raises(InputError, match="seed"):
        robot_only_ik().solve(make_pose(np.eye(3), [0.5, 0.0, 0.3]), seed)


def test_ik_rejects_non_rigid_targets():
    with pytest.raises(InputError, match="not orthonormal"):
        robot_only_ik().solve(np.diag([1.0, 1.0, 2.0, 1.0]))


def test_a_step_is_minks_qp_solution_with_or_without_an_active_limit():
    # _step solves the unconstrained minimum directly where it keeps within the limits, and
    # hands the QP to daqp where it does not: both must be what mink.solve_ik returns.
    import mink

    ik = robot_only_ik()
    rng = np.random.default_rng(3)
    constrained = 0
    for trial in range(30):
        q = ik._q.copy()
        # Half the seeds sit near a limit of joint 4, where a long step must stop at it.
        q[ik.qpos_ids] = np.clip(panda.HOME + rng.uniform(-0.6, 0.6, 7), ik._lower, ik._upper)
        if trial % 2:
            q[ik.qpos_ids[3]] = ik._upper[3] - 1e-3
        ik.configuration.update(q)
        ik.posture.set_target(q)
        target = _fk(ik.model, np.clip(q[ik.qpos_ids] + rng.uniform(-0.5, 0.5, 7), ik._lower, ik._upper))
        ik.task.set_target(mink.SE3.from_matrix(target))
        expected = mink.solve_ik(ik.configuration, [ik.task, ik.posture], 1.0, "daqp",
                                 damping=ik.config.damping, limits=ik.limits)
        problem = mink.build_ik(ik.configuration, [ik.task, ik.posture], 1.0, damping=ik.config.damping,
                                limits=ik.limits)
        free = np.linalg.solve(problem.P, -problem.q)
        constrained += bool(np.any(problem.G @ free > problem.h))
        np.testing.assert_allclose(ik._step(), expected, atol=1e-7)
    assert 3 <= constrained <= 27  # both branches are compared


def test_the_fingers_rest_mid_range_so_no_step_starts_at_their_limits():
    ik = robot_only_ik()
    for joint in panda.FINGER_JOINTS:
        j = ik.model.joint(joint).id
        assert ik._q[ik.model.jnt_qposadr[j]] == pytest.approx(ik.model.jnt_range[j].mean())


def test_the_unchecked_solve_answers_as_the_checked_one():
    ik = robot_only_ik()
    rng = np.random.default_rng(5)
    for _ in range(10):
        T = _fk(ik.model, np.clip(panda.HOME + rng.uniform(-0.5, 0.5, 7), panda.Q_MIN + 0.05, panda.Q_MAX - 0.05))
        seed = panda.HOME + rng.uniform(-0.2, 0.2, 7)
        checked, unchecked = ik.solve(T, seed), ik.solve_checked(T, seed)
        assert checked.reachable == unchecked.reachable
        np.testing.assert_array_equal(checked.q, unchecked.q)
