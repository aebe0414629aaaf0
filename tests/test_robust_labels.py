"""The robust-label rule on a hand-made scene: a grasp with room to spare stays a positive, one
that succeeds only at its exact pose is fragile. That one is a tall box 1.5 mm wider than the
open hand: at the exact pre-grasp each open finger sinks 0.75 mm into it, within the arm's 1 mm
tolerance, and a perturbation of a few tenths of a millimetre sinks one deeper."""

import numpy as np
import pytest

from nbv_mj.geometry import make_pose
from nbv_mj.sim.scenes.model import PlacedObject, Scene
from nbv_mj.training.grasp_trial import GraspWorld, Outcome
from nbv_mj.training.robust_labels import Perturbation, robust_trial

# TCP x (closing) along world y, z (approach) straight down.
TOP_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@pytest.fixture(scope="module")
def two_box_world(tmp_path_factory, box_model):
    folder = tmp_path_factory.mktemp("robust_boxes")
    narrow = box_model(folder, "narrow", (0.03, 0.03, 0.08))
    wide = box_model(folder, "wide", (0.03, 0.0815, 0.2))  # 0.75 mm too wide each side
    objects = (PlacedObject("a", "narrow", (0.5, 0.1, 0.04), (1, 0, 0, 0)),
               PlacedObject("b", "wide", (0.5, -0.1, 0.1), (1, 0, 0, 0)))
    return GraspWorld(Scene("packed", 0, str(folder), objects, (0.0,) * 7),
                      {m.name: m for m in (narrow, wide)})


def test_a_grasp_with_room_stays_positive_and_a_tight_one_is_fragile(two_box_world):
    roomy = make_pose(TOP_DOWN, [0.5, 0.1, 0.06])
    tight = make_pose(TOP_DOWN, [0.5, -0.1, 0.13])  # the pre-grasp's fingers are beside the box
    assert two_box_world.trial(roomy).success and two_box_world.trial(tight).success  # both hold exactly
    perturbation = Perturbation(0.002, 2.0, repeats=4)
    kept, ran = robust_trial(two_box_world, roomy, perturbation, np.random.default_rng(0))
    assert kept.outcome == Outcome.SUCCESS and ran == 2  # stops once 1 of 4 held (the default share)
    dropped, ran = robust_trial(two_box_world, tight, perturbation, np.random.default_rng(0))
    assert dropped.outcome == Outcome.FRAGILE and not dropped.success and ran == 5  # none of 4 held
    # Without perturbation both are positives.
    still = Perturbation(0.0, 0.0, repeats=4)
    assert robust_trial(two_box_world, tight, still, np.random.default_rng(0))[0].success


def test_a_failure_is_not_retried(two_box_world):
    result, ran = robust_trial(two_box_world, make_pose(TOP_DOWN, [0.62, 0.0, 0.05]), Perturbation(),
                               np.random.default_rng(0))
    assert result.outcome == Outcome.EMPTY and ran == 1


class _ScriptedWorld:
    """A stand-in for GraspWorld whose trials succeed or fail in a given order."""

    def __init__(self, successes: list[bool]):
        self.successes = list(successes)

    def trial(self, T):
        from nbv_mj.training.grasp_trial import TrialResult

        return TrialResult(Outcome.SUCCESS if self.successes.pop(0) else Outcome.SLIPPED, 0.05)


@pytest.mark.parametrize("hold_share, outcome, ran", [(0.75, Outcome.FRAGILE, 4), (0.5, Outcome.SUCCESS, 5),
                                                      (0.25, Outcome.SUCCESS, 2), (1.0, Outcome.FRAGILE, 3)])
def test_the_hold_share_sets_how_many_perturbed_trials_must_succeed(hold_share, outcome, ran):
    # The exact trial holds, then the perturbed ones go hold, fail, fail, hold.
    world = _ScriptedWorld([True, True, False, False, True])
    result, trials = robust_trial(world, np.eye(4), Perturbation(repeats=4, hold_share=hold_share),
                                  np.random.default_rng(0))
    assert (result.outcome, trials) == (outcome, ran)  # it stops once the share is reached or out of reach
