"""Grasp execution on the simulated Panda: pre-grasp, straight approach, constant-force close,
lift, and the paper's success test (target lifted and still between the fingers)."""

from dataclasses import replace

import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import make_pose, rotation_angle
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.robot.grasp_execution import (
    GraspExecutionConfig,
    GraspMotionError,
    GraspPlan,
    approach_poses,
    execute_grasp,
    grasp_plan_failure,
    judge_grasp,
    plan_entry,
    plan_grasp,
    replan_grasp,
)
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.simulation import ArmCollisionChecker, Simulation

BOX_SIZE = (0.05, 0.035, 0.08)  # the short side (y) is the one the fingers close across
CONFIG = GraspExecutionConfig()


@pytest.fixture(scope="module")
def box(tmp_path_factory, box_model):
    return box_model(tmp_path_factory.mktemp("objects"), "box", BOX_SIZE)


def _top_down(position, closing=(0.0, 1.0, 0.0)) -> np.ndarray:
    """TCP pose with z (approach) pointing down and x (closing) along ``closing``."""
    z = np.array([0.0, 0.0, -1.0])
    x = np.asarray(closing, dtype=float)
    return make_pose(np.column_stack([x, np.cross(z, x), z]), position)


def _run(sim: Simulation, target: str, T_grasp: np.ndarray):
    """Plan and execute like the episode does; returns (plan, verdict, lifted, width)."""
    robot = SimRobot(sim)
    try:
        plan = plan_grasp(robot_only_ik(), T_grasp, robot.joint_state().position, CONFIG)
        if plan is None or not ArmCollisionChecker(sim).free(plan.pregrasp_q):
            return None, None, 0.0, 0.0
        z0 = sim.object_pose(target)[0][2]
        width = execute_grasp(robot, plan, 0.08, CONFIG)
        lifted = sim.object_pose(target)[0][2] - z0
        return plan, judge_grasp(lifted, width, sim.held_by_fingers(target), CONFIG), lifted, width
    finally:
        robot.camera.close()


def test_top_down_grasp_lifts_a_lone_box(box, resting_box, hand_scene):
    sim = Simulation(hand_scene((resting_box("target", box, 0.5, 0.02),)), {"box": box})
    sim.settle()
    centre = sim.object_pose("target")[0]
    plan, verdict, lifted, width = _run(sim, "target", _top_down(centre))
    assert plan is not None
    assert verdict.success, verdict.reason
    assert lifted == pytest.approx(CONFIG.lift_height, abs=0.015)
    assert width == pytest.approx(BOX_SIZE[1], abs=0.004)  # closed on the short side
    assert sim.held_by_fingers("target")
    # The box hangs between the fingers: its centre sits on the TCP's approach axis.
    tcp = sim.data.site_xpos[sim.model.site("tcp").id]
    assert np.linalg.norm(sim.object_pose("target")[0][:2] - tcp[:2]) < 0.01


def test_grasp_in_empty_space_fails(box, resting_box, hand_scene):
    sim = Simulation(hand_scene((resting_box("target", box, 0.5, 0.1),)), {"box": box})
    sim.settle()
    z0 = sim.object_pose("target")[0][2]
    plan, verdict, lifted, width = _run(sim, "target", _top_down([0.5, -0.06, 0.04]))
    assert plan is not None  # reachable and free: it is executed, and fails
    assert not verdict.success
    assert width <= CONFIG.min_width
    assert abs(sim.object_pose("target")[0][2] - z0) < 0.005 and abs(lifted) < 0.005


def test_unreachable_grasp_has_no_motion_plan():
    ik = robot_only_ik()
    assert plan_grasp(ik, _top_down([1.2, 0.0, 0.05]), ik.home_q, CONFIG) is None
    # Out of reach already at the pre-grasp, the first pose of the motion.
    assert grasp_plan_failure(ik, _top_down([1.2, 0.0, 0.05]), ik.home_q, CONFIG) == "pre-grasp"
    assert grasp_plan_failure(ik, _top_down([0.5, 0.0, 0.05]), ik.home_q, CONFIG) is None


def test_an_approach_through_a_neighbour_collides(box, resting_box, hand_scene):
    # The target stands 2 cm from a neighbour across the closing direction: the open fingers
    # come down on the neighbour, though the pre-grasp above it is free.
    objects = (resting_box("target", box, 0.5, 0.0), resting_box("other", box, 0.5, 0.055))
    sim = Simulation(hand_scene(objects), {"box": box})
    sim.settle()
    checker = ArmCollisionChecker(sim)
    ik = robot_only_ik()
    centre = sim.object_pose("target")[0]
    plan = plan_grasp(ik, _top_down(centre), ik.home_q, CONFIG)
    assert checker.free(plan.pregrasp_q) and not checker.free(plan.approach_q)
    # Turned 90 degrees the fingers close along x, away from the neighbour: all of it is free.
    along_x = _top_down(centre, closing=(1.0, 0.0, 0.0))
    plan = plan_grasp(ik, along_x, ik.home_q, CONFIG)
    assert plan is not None and len(plan.approach_q) == CONFIG.approach_steps + 1
    assert checker.free(plan.approach_q)
    # The plan starts at the pre-grasp straight above the grasp and ends at the grasp itself.
    above = along_x[:3, 3] + [0.0, 0.0, CONFIG.pregrasp_offset]
    np.testing.assert_allclose(ik.forward(plan.pregrasp_q)[:3, 3], above, atol=2e-3)
    np.testing.assert_allclose(ik.forward(plan.approach_q[-1])[:3, 3], along_x[:3, 3], atol=2e-3)
    # A pre-grasp inside the neighbour collides.
    inside = plan_grasp(ik, _top_down(sim.object_pose("other")[0] - [0.0, 0.0, CONFIG.pregrasp_offset]),
                        ik.home_q, CONFIG)
    assert inside is not None and not checker.free(inside.pregrasp_q)


def test_the_entry_runs_along_the_approach_axis():
    # Up to entry_offset behind the pre-grasp, and the joint path through it keeps the TCP on
    # that axis.
    ik = robot_only_ik()
    tilted = make_pose(np.array([[1.0, 0.0, 0.0], [0.0, -np.cos(0.6), -np.sin(0.6)],
                                 [0.0, np.sin(0.6), -np.cos(0.6)]]), [0.5, 0.05, 0.08])
    plan = plan_grasp(ik, tilted, ik.home_q, CONFIG)
    assert plan.entry_q is None
    entered = replace(plan, entry_q=plan_entry(ik, tilted, plan, CONFIG))
    assert entered.entry_q.shape == (CONFIG.approach_steps, 7)
    axis, pregrasp = tilted[:3, 2], ik.forward(plan.pregrasp_q)[:3, 3]
    np.testing.assert_allclose(ik.forward(entered.entry_q[0])[:3, 3] - pregrasp, -CONFIG.entry_offset * axis, atol=2e-3)
    path = entered.to_pregrasp_q
    np.testing.assert_array_equal(path[-1], plan.pregrasp_q)
    for a, b in zip(path[:-1], path[1:]):
        for s in np.linspace(0.0, 1.0, 5):
            p = ik.forward(a + s * (b - a))[:3, 3] - pregrasp
            assert np.linalg.norm(p - np.dot(p, axis) * axis) < 0.005
    # Far out, approached from the base's side, the grasp is in reach and its entry is not.
    towards_base = np.array([-np.sin(np.radians(40.0)), 0.0, -np.cos(np.radians(40.0))])
    y = np.array([0.0, 1.0, 0.0])
    far = make_pose(np.column_stack([y, np.cross(towards_base, y), towards_base]), [0.6, 0.0, 0.05])
    far_plan = plan_grasp(ik, far, ik.home_q, CONFIG)
    assert far_plan is not None and plan_entry(ik, far, far_plan, CONFIG) is None


def test_a_replan_keeps_the_joints_that_still_fit_the_grasp():
    ik = robot_only_ik()
    T = _top_down([0.5, 0.0, 0.05])
    plan = plan_grasp(ik, T, ik.home_q, CONFIG)
    same = replan_grasp(ik, T, plan, CONFIG)
    np.testing.assert_allclose(same.approach_q, plan.approach_q, atol=1e-12)
    np.testing.assert_allclose(same.lift_q, plan.lift_q, atol=1e-12)
    # Turned 3 degrees about the approach: every pose is solved again, near the old joints.
    c, s = np.cos(np.radians(3.0)), np.sin(np.radians(3.0))
    turned = T @ make_pose([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])
    moved = replan_grasp(ik, turned, plan, CONFIG)
    assert moved is not None and 0.02 < np.abs(moved.approach_q - plan.approach_q).max() < 0.2
    for q, pose in zip(moved.approach_q, approach_poses(turned, CONFIG.pregrasp_offset, CONFIG.approach_steps)):
        np.testing.assert_allclose(ik.forward(q)[:3, 3], pose[:3, 3], atol=1e-3)
        assert rotation_angle(ik.forward(q)[:3, :3], pose[:3, :3]) < 1e-2
    # Out of reach it is no plan, as from a seed.
    assert replan_grasp(ik, _top_down([1.2, 0.0, 0.05]), plan, CONFIG) is None


@pytest.mark.parametrize("lifted, width, held, success", [
    (0.1, 0.03, True, True), (0.04, 0.03, True, False), (0.1, 0.001, True, False),
    (0.1, 0.03, False, False)])
def test_success_needs_lift_width_and_contact(lifted, width, held, success):
    assert judge_grasp(lifted, width, held).success is success


class _RefusingRobot:
    """A robot whose joint motions the controller refuses after the first ``allowed``."""

    def __init__(self, allowed: int):
        self.allowed = allowed

    def joint_state(self):
        from nbv_mj.robot.interface import JointState

        return JointState(np.zeros(7), np.zeros(7), 0.0)

    def open_gripper(self, width):
        pass

    def grasp(self, force):
        return 0.03

    def execute_joint_trajectory(self, waypoints, speed_scale=1.0, duration=None, hold=None):
        if self.allowed == 0:
            raise InputError("ruckig could not time the segment")
        self.allowed -= 1


@pytest.mark.parametrize("allowed, step", [(0, "pre-grasp"), (1, "approach"), (2, "lift")])
def test_an_infeasible_grasp_motion_step_is_named(allowed, step):
    plan = GraspPlan(np.zeros(7), np.zeros((5, 7)), np.zeros(7))
    with pytest.raises(GraspMotionError, match=f"at the {step} step: ruckig could not time"):
        execute_grasp(_RefusingRobot(allowed), plan, 0.05)


def test_approach_poses_run_from_the_pregrasp_to_the_grasp():
    down = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) pointing down
    poses = approach_poses(make_pose(down, [0.1, 0.1, 0.05]), 0.06, 4)
    assert poses.shape == (5, 4, 4)
    assert poses[0, 2, 3] == pytest.approx(0.11) and poses[-1, 2, 3] == pytest.approx(0.05)


class _RecordingRobot(_RefusingRobot):
    """A robot that records the timing of each joint motion it is asked for."""

    def __init__(self):
        super().__init__(allowed=10)
        self.motions = []

    def execute_joint_trajectory(self, waypoints, speed_scale=1.0, duration=None, hold=None):
        self.motions.append((len(waypoints), speed_scale, duration, hold))


def test_the_arm_lifts_as_the_grasp_trial_does():
    from nbv_mj.physics import PhysicsConfig

    physics = PhysicsConfig(lift_time=0.7, hold_time=0.25)
    robot = _RecordingRobot()
    plan = GraspPlan(np.zeros(7), np.zeros((5, 7)), np.zeros(7))
    execute_grasp(robot, plan, 0.05, GraspExecutionConfig(physics=physics))
    pregrasp, approach, lift = robot.motions
    assert pregrasp[0] == 2  # straight from where the arm is
    assert pregrasp[2] is None and approach[2] is None  # time-optimal
    assert lift == (2, 1.0, 0.7, 0.25)  # the physics' lift time and hold, as GraspWorld.trial lifts
    robot.motions.clear()
    execute_grasp(robot, replace(plan, entry_q=np.ones((4, 7))), 0.05, GraspExecutionConfig(physics=physics))
    assert robot.motions[0][0] == 6  # by way of the entry's 4 poses
