"""Labels against the arm: the arm's outcome of one grasp, and the agreement summary."""

import mujoco
import numpy as np
import pytest

from nbv_mj.geometry import make_pose
from nbv_mj.robot import panda
from nbv_mj.robot.grasp_execution import GraspExecutionConfig
from nbv_mj.robot.ik import PoseIK
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.simulation import Simulation
from nbv_mj.training.execution_agreement import agreement_summary, arm_outcome

STATE = mujoco.mjtState.mjSTATE_INTEGRATION
TOP_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # x closes along y


def test_the_arm_lifts_a_box_and_cannot_reach_past_the_table(tmp_path, box_model, resting_box, hand_scene):
    box = box_model(tmp_path, "box", (0.05, 0.035, 0.08))
    sim = Simulation(hand_scene((resting_box("target", box, 0.5, 0.0), resting_box("other", box, 0.5, 0.2))),
                     {"box": box})
    sim.settle()
    rest = np.empty(mujoco.mj_stateSize(sim.model, STATE))
    mujoco.mj_getState(sim.model, sim.data, rest, STATE)
    robot = SimRobot(sim)
    ik = PoseIK(panda.panda_spec().compile(), panda.TCP_SITE, list(panda.ARM_JOINTS), panda.HOME)
    try:
        top = make_pose(TOP_DOWN, sim.object_pose("target")[0] + [0.0, 0.0, 0.02])
        assert arm_outcome(sim, robot, ik, top, GraspExecutionConfig()) == "succeeded"
        mujoco.mj_setState(sim.model, sim.data, rest, STATE)
        mujoco.mj_forward(sim.model, sim.data)
        assert arm_outcome(sim, robot, ik, top, GraspExecutionConfig(), target="other") == "failed"
        assert arm_outcome(sim, robot, ik, make_pose(TOP_DOWN, [1.6, 0.0, 0.05]), GraspExecutionConfig()) == "no_ik"
    finally:
        robot.camera.close()


def test_the_summary_counts_the_confusion_and_the_first_trials():
    rows = [{"label": 1, "datagen": "success", "arm": "succeeded"},
            {"label": 0, "datagen": "fragile", "arm": "succeeded"},
            {"label": 0, "datagen": "slipped", "arm": "failed"},
            {"label": 1, "datagen": "success", "arm": "failed"},
            {"label": 0, "datagen": "collision", "arm": "no_ik"}]
    s = agreement_summary(rows)
    assert (s["grasps"], s["executed"], s["no_motion_plan"]["no_ik"]) == (5, 4, 1)
    assert (s["label_positive_arm_success"], s["label_negative_arm_success"],
            s["label_negative_arm_failure"], s["label_positive_arm_failure"]) == (1, 1, 1, 1)
    assert s["agreement"] == pytest.approx(0.5) and s["first_trial_agreement"] == pytest.approx(0.75)
    assert s["arm_success_by_datagen_outcome"] == {"fragile": "1 / 1", "slipped": "0 / 1", "success": "1 / 2"}
