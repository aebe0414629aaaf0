"""The hook the episode loops call: started, after every policy update, and finished.

The base class does nothing, so an episode without an observer (the default, ``None``) pays
nothing; :class:`Observers` fans one call out to several.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # typing only: this module stays import-free for the episode loops
    from nbv_mj.policies.loop import EpisodeResult
    from nbv_mj.policies.policy import Decision, Policy
    from nbv_mj.robot.interface import DepthFrame, Robot


class EpisodeObserver:
    """Override the events you need; every one is a no-op here."""

    def started(self, robot: Robot, policy: Policy) -> None:
        """The policy is activated on its target box; the search starts now."""

    def updated(self, frame: DepthFrame, policy: Policy, decision: Decision) -> None:
        """One policy update ran on ``frame`` and answered ``decision``."""

    def finished(self, result: EpisodeResult, decision: Decision | None) -> None:
        """The episode ended; ``result`` is final, ``decision`` the search's last (None when a
        stop came before the search ended)."""


class Observers(EpisodeObserver):
    """Several observers in order, as one."""

    def __init__(self, *observers: EpisodeObserver) -> None:
        self.observers = observers

    def started(self, robot, policy) -> None:
        for o in self.observers:
            o.started(robot, policy)

    def updated(self, frame, policy, decision) -> None:
        for o in self.observers:
            o.updated(frame, policy, decision)

    def finished(self, result, decision) -> None:
        for o in self.observers:
            o.finished(result, decision)
