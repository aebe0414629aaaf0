"""The grasp diagnostic: the failure classes on hand-made rows, and one rerun trial whose
recorded steps agree with the episode's own verdict."""

from __future__ import annotations

import pytest

from nbv_mj.experiments.grasp_anatomy import anatomy, failure_class, label_verdict
from nbv_mj.experiments.protocol import policy_config
from nbv_mj.grasping.detection import VGN
from nbv_mj.paths import asset_path
from nbv_mj.robot.grasp_execution import GRASP_STEPS
from nbv_mj.sim.object_sets import shared_objects_root

needs_assets = pytest.mark.skipif(
    not (shared_objects_root() / "vgn" / "packed" / "test").is_dir() or not asset_path("weights", "vgn.pt").exists(),
    reason="shared VGN objects or shipped weights not present")


def _row(lags=(0.0, 0.0, 0.0, 0.0), heights=(0.05, 0.05, 0.05, 0.05), contacts=(), held="t", outcome="success",
         between=("t",)):
    steps = {s: {"lag": lag, "contacts": list(contacts), "heights": {"t": h, "n": 0.04},
                 "between_fingers": list(between)} for s, lag, h in zip(GRASP_STEPS, lags, heights)}
    return {"target": "t", "start_heights": {"t": 0.05, "n": 0.04}, "steps": steps,
            "label": {"outcome": outcome, "held": held}}


def test_failure_classes():
    assert failure_class(_row(lags=(0.01, 0.3, 0.3, 0.3), contacts=["hand/table"])) == "arm jammed (approach, table)"
    assert failure_class(_row(lags=(0.7, 0.7, 0.7, 0.7), contacts=["left_finger/n"])) == "arm jammed (pre-grasp, object)"
    assert failure_class(_row(heights=(0.05, 0.05, 0.02, 0.02))) == "target knocked (close)"
    assert failure_class(_row(heights=(0.05, 0.05, 0.05, 0.045))) == "target dropped in the lift"
    assert failure_class(_row(heights=(0.05, 0.05, 0.05, 0.14))) == "target lifted, not between both fingers"
    assert failure_class(_row(between=("n",))) == "fingers closed on another object"
    assert failure_class(_row(between=())) == "fingers closed on nothing"
    assert label_verdict(_row()) == "label: success on the target"
    assert label_verdict(_row(held="n")) == "label: success on another object"
    assert label_verdict(_row(outcome="slipped", held=None)) == "label: failure"


@needs_assets
def test_a_rerun_grasp_records_its_steps_and_label():
    # trial 0 of the unfiltered initial-view run (one view, then the grasp)
    row = anatomy(1000003000, "unfiltered", "initial-view", policy_config("unfiltered"), VGN(), "vgn:packed/test")
    assert row["outcome"] in ("succeeded", "failed") and list(row["steps"]) == list(GRASP_STEPS)
    assert row["label"]["outcome"] in ("success", "collision", "empty", "slipped", "squeezed")
    rise = row["steps"]["lift"]["heights"][row["target"]] - row["start_heights"][row["target"]]
    # the observer's heights tell what the episode's judge told: lifted by more than half of 10 cm
    assert (rise > 0.05) == (row["outcome"] == "succeeded")
    assert row["steps"]["close"]["width"] > 0.002 or row["outcome"] == "failed"
    if row["outcome"] == "succeeded":  # held between both fingers, as the judge found
        assert row["target"] in row["steps"]["lift"]["between_fingers"]
