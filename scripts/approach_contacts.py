"""What blocks a policy's grasp approach? The contacts behind each "no plan" trial.

Runs seeded episodes of a policy (the trials of ``nbv-mj run`` with the same scene and seed)
and, for every grasp whose approach the simulator's :class:`ApproachChecker` refuses, prints
the robot body and the scene body in contact and the deepest penetration at each approach step.

    MUJOCO_GL=egl .venv/bin/python scripts/approach_contacts.py --policy top-view \\
        --scene assets/scenes/generated/b_occluded.yaml --trials 3
"""

from __future__ import annotations

import mujoco
import numpy as np
from seeded_episodes import episode_parser, seeded_episodes

from nbv_mj.sim.simulation import ApproachChecker


def penetrations(checker: ApproachChecker, approach_q: np.ndarray) -> dict[tuple[int, str, str], float]:
    """Deepest penetration (m) per (approach step, robot body, other body) beyond the checker's depth."""
    model, data = checker.sim.model, checker.data
    robot = set(checker.sim.robot_geoms.tolist())
    deepest: dict[tuple[int, str, str], float] = {}
    for k, q in enumerate(np.atleast_2d(approach_q)):
        data.qpos[checker._arm] = q
        mujoco.mj_forward(model, data)
        for contact in data.contact[:data.ncon]:
            if contact.dist >= -checker.depth or (contact.geom1 in robot) == (contact.geom2 in robot):
                continue
            ours, theirs = (contact.geom1, contact.geom2) if contact.geom1 in robot else (contact.geom2, contact.geom1)
            key = (k, model.body(model.geom_bodyid[ours]).name, model.body(model.geom_bodyid[theirs]).name)
            deepest[key] = max(deepest.get(key, 0.0), -float(contact.dist))
    return deepest


def main() -> None:
    args = episode_parser(__doc__.split("\n")[0], trials=3).parse_args()
    check = ApproachChecker.__call__

    def reporting_check(self, approach_q):
        free = check(self, approach_q)
        if not free:
            for (k, ours, theirs), depth in sorted(penetrations(self, approach_q).items()):
                print(f"  approach step {k}: {ours} in {theirs} by {100 * depth:.1f} cm")
        return free

    ApproachChecker.__call__ = reporting_check  # the episode checks every grasp through it
    for t, _, result in seeded_episodes(args):
        print(f"trial {t}: target {result.target}, {result.outcome} ({result.reason})")


if __name__ == "__main__":
    main()
