"""Robust grasp labels: a positive is a grasp that still holds under small pose errors.

A detector on a 7.5 mm grid cannot place a grasp more precisely than a few millimetres and
degrees, and the arm executes it with errors of that size too. So a first success counts as a
positive only if enough of a few re-trials at perturbed poses (:class:`Perturbation`, about one
voxel's quantisation error) succeed as well; otherwise it is labelled ``FRAGILE``, a negative.
The re-trials stop as soon as that share is reached or out of reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import make_pose
from nbv_mj.training.grasp_trial import GraspWorld, Outcome, TrialResult


@dataclass(frozen=True)
class Perturbation:
    """Gaussian pose noise of re-trials: about one voxel's quantisation error (a uniform error
    over a 7.5 mm voxel has a 2.2 mm standard deviation per axis)."""

    shift_m: float = 0.002  # standard deviation per axis
    turn_deg: float = 2.0  # standard deviation per rotation-vector component
    repeats: int = 4  # perturbed trials per grasp
    hold_share: float = 0.25  # share of perturbed trials that must succeed to keep a first success

    def __post_init__(self) -> None:
        if self.shift_m < 0 or self.turn_deg < 0 or self.repeats < 1:
            raise ConfigError(f"perturbation needs shift_m, turn_deg >= 0 and repeats >= 1, got {self}")
        if not 0.0 < self.hold_share <= 1.0:
            raise ConfigError(f"perturbation.hold_share must lie in (0, 1], got {self.hold_share}")

    @property
    def must_hold(self) -> int:
        """The perturbed trials that must succeed: ``hold_share`` of ``repeats``, rounded up."""
        return math.ceil(self.hold_share * self.repeats - 1e-9)

    def apply(self, T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        turn = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(self.turn_deg), 3)).as_matrix()
        return make_pose(T[:3, :3] @ turn, T[:3, 3] + rng.normal(0.0, self.shift_m, 3))


def robust_trial(world: GraspWorld, T_world_tcp: np.ndarray, perturbation: Perturbation,
                 rng: np.random.Generator) -> tuple[TrialResult, int]:
    """The trial at ``T_world_tcp``; a success stays one only if ``perturbation.must_hold`` of its
    ``perturbation.repeats`` perturbed re-trials succeed, else it becomes ``FRAGILE``.

    Returns:
        The result (a success keeps the exact trial's width) and the number of trials run.
    """
    first = world.trial(T_world_tcp)
    if not first.success:
        return first, 1
    need = perturbation.must_hold
    held = failed = 0
    while held < need and failed <= perturbation.repeats - need:
        if world.trial(perturbation.apply(T_world_tcp, rng)).success:
            held += 1
        else:
            failed += 1
    result = first if held >= need else TrialResult(Outcome.FRAGILE, first.width)
    return result, 1 + held + failed
