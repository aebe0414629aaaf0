"""Grasp trials in the free-hand world (``GraspWorld``): success, empty space, a colliding
pre-grasp and an approach that pushes on a lone box, independent trials, and the yaws the hand
is free at."""

import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import make_pose
from nbv_mj.robot import panda
from nbv_mj.training.grasp_trial import Outcome, TrialConfig

# TCP x (closing) along world y, z (approach) straight down.
TOP_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def test_centred_top_down_grasp_on_box_succeeds(box_world):
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.0, 0.06]))  # 2 cm below the top face
    assert result.outcome == Outcome.SUCCESS
    assert result.width == pytest.approx(0.03, abs=2e-3)  # closes on box_a's 3 cm side (conftest)


def test_grasp_on_empty_space_fails(box_world):
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.12, 0.05]))
    assert result.outcome == Outcome.EMPTY and not result.success


def test_a_pregrasp_inside_the_box_collides(box_world):
    # At the pre-grasp, 6 cm above a TCP on the table, one open finger is inside the box.
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.04, 0.0]))
    assert result.outcome == Outcome.COLLISION


def test_an_approach_that_meets_the_box_pushes_as_the_arm_does(box_world):
    # TCP 6 cm below the top face: the palm (4.5 cm behind the TCP) meets the box on the way
    # down. The arm's approach stops on it and the fingers close on the box, so the trial does.
    pose = make_pose(TOP_DOWN, [0.5, 0.0, 0.02])
    result = box_world.trial(pose)
    assert result.outcome == Outcome.SUCCESS
    assert result.width == pytest.approx(0.03, abs=2e-3)
    assert box_world.trial(pose) == result  # the approach under physics starts from rest too


def test_trials_are_independent(box_world):
    pose = make_pose(TOP_DOWN, [0.5, 0.0, 0.06])
    first = box_world.trial(pose)
    box_world.trial(make_pose(TOP_DOWN, [0.52, 0.0, 0.07]))
    assert box_world.trial(pose) == first


def test_free_yaws_on_top_and_next_to_the_table(box_world):
    yaws = 2 * np.pi * np.arange(12) / 12
    # From the top the box is at most 5.9 cm across: every yaw fits the 8 cm opening.
    assert box_world.free_yaws(make_pose(TOP_DOWN, [0.5, 0.0, 0.06]), yaws).all()
    # Approaching the box's side 1.5 cm above the table: the palm or a finger hits the table.
    side = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    assert not box_world.free_yaws(make_pose(side, [0.49, 0.0, 0.015]), yaws).any()


def test_resting_objects_sleep_during_the_trial_and_wake_for_the_next(box_set):
    """MuJoCo's sleeping skips a resting object's physics during the squeeze and lift; every
    trial starts with all awake, and the world's option is left as compiled."""
    import mujoco

    from nbv_mj.sim.object_sets import load_object_set
    from nbv_mj.sim.scenes.model import PlacedObject, Scene
    from nbv_mj.training.grasp_trial import GraspWorld

    models = {m.name: m for m in load_object_set(box_set)}
    boxes = (PlacedObject("object_0", "box_a", (0.5, 0.0, 0.0), (1, 0, 0, 0)),
             PlacedObject("object_1", "box_a", (0.3, 0.2, 0.0), (1, 0, 0, 0)))
    world = GraspWorld(Scene("packed", 0, str(box_set), boxes, (0.0,) * 7), models)
    flags = world.model.opt.enableflags
    pose = make_pose(TOP_DOWN, [0.5, 0.0, 0.06])
    assert world.trial(pose).success
    far_tree = world.model.body_treeid[world.object_bodies[1]]
    held_tree = world.model.body_treeid[world.object_bodies[0]]
    assert world.data.tree_asleep[far_tree] >= 0  # the distant box slept through the lift
    assert world.data.tree_asleep[held_tree] < 0  # the lifted one did not
    assert world.model.opt.enableflags == flags
    assert not flags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    assert world.trial(pose) == world.trial(pose)


def test_approach_step_longer_than_the_pads_is_refused():
    TrialConfig(approach_step=panda.PAD_HEIGHT)
    with pytest.raises(InputError, match="approach_step"):
        TrialConfig(approach_step=panda.PAD_HEIGHT + 0.001)
