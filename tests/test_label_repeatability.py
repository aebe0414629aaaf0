"""Label repeatability: datagen's physics trials repeat exactly, and perturbations are counted."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from nbv_mj.errors import ConfigError
from nbv_mj.training.label_repeatability import Perturbation, label_repeatability


def test_trials_repeat_exactly_and_a_zero_perturbation_flips_nothing(datagen_config, tmp_path):
    config = datagen_config(tmp_path / "unused", grasps_per_scene=12, robust=None)
    still = label_repeatability(config, scenes=1, perturbation=Perturbation(0.0, 0.0, repeats=2))
    assert 0 < still["physics_grasps"] <= 12
    assert still["exact_repeat_agreement"] == 1.0  # a trial is a function of the scene and pose
    assert still["perturbed_flip_rate"] == 0.0 and still["best_accuracy_on_these_labels"] == 1.0
    moved = label_repeatability(config, scenes=1, perturbation=Perturbation(0.01, 10.0, repeats=2))
    assert moved["physics_grasps"] == still["physics_grasps"] and moved["exact_repeat_agreement"] == 1.0
    assert 0.0 <= moved["perturbed_flip_rate"] <= 1.0
    assert not (tmp_path / "unused").exists()  # a diagnostic writes no dataset


def test_robust_labels_are_the_perturbed_trials_positives(datagen_config, tmp_path):
    config = datagen_config(tmp_path / "unused", grasps_per_scene=12)
    single = label_repeatability(replace(config, robust=None), scenes=1, perturbation=Perturbation(repeats=2))
    robust = label_repeatability(config, scenes=1, perturbation=Perturbation(repeats=2))
    assert robust["success_share"] == single["success_share"]  # the same first trials
    assert robust["positive_share"] <= single["positive_share"] == single["success_share"]
    assert robust["exact_repeat_agreement"] == 1.0 and 0.0 <= robust["robust_share_of_positives"] <= 1.0


def test_a_perturbation_moves_and_turns_the_pose():
    T = np.eye(4)
    moved = Perturbation(0.002, 2.0).apply(T, np.random.default_rng(0))
    assert 0 < np.linalg.norm(moved[:3, 3]) < 0.02
    assert np.allclose(moved[:3, :3] @ moved[:3, :3].T, np.eye(3)) and not np.allclose(moved[:3, :3], np.eye(3))


@pytest.mark.parametrize("bad", [dict(shift_m=-1.0), dict(turn_deg=-1.0), dict(repeats=0), dict(hold_share=0.0),
                                 dict(hold_share=1.5)])
def test_bad_perturbations_are_refused(bad):
    with pytest.raises(ConfigError):
        Perturbation(**bad)
