"""Grasp selection: the best detected grasp on the target that the arm can execute.

Each update's detections, best first, are filtered to those on the target, and the first whose
whole motion has IK solutions is chosen, trying each as detected, with its fingers swapped and
with steeper approaches. With the hand check on (``map_collision_depth`` > 0), the open hand
must also stay out of the map on its way to the pre-grasp (:mod:`nbv_mj.policies.hand_path`);
with the table check on (``table_depth`` > 0), the arm and hand must stay above the table
along the approach (:mod:`nbv_mj.robot.table_clearance`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import approach_tilt, fingers_swapped, invert, steeper_approach
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.policies.config import SelectionConfig
from nbv_mj.kernels.hand_clearance import HandClearance
from nbv_mj.policies.hand_path import open_hand_points, site_path
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.robot.grasp_execution import (
    MAX_WIDTH,
    GraspExecutionConfig,
    GraspPlan,
    plan_entry,
    plan_grasp,
    replan_grasp,
)
from nbv_mj.robot.ik import PoseIK
from nbv_mj.robot.table_clearance import TableClearance


@dataclass(frozen=True, eq=False)
class PlannedGrasp(Grasp):
    """A grasp chosen for execution, with the kinematic plan that executes it."""

    plan: GraspPlan

    @property
    def q(self) -> np.ndarray:
        """Joint configuration at the grasp pose."""
        return self.plan.approach_q[-1]


def grasps_box(grasp: Grasp, bbox_min: np.ndarray, bbox_max: np.ndarray, rule: str, margin: float) -> bool:
    """Whether ``grasp`` grasps the box ``[bbox_min, bbox_max]`` (base frame): by ``rule`` "tcp"
    (the authors' code) its TCP lies strictly inside, by "fingertips" both fingertips (TCP +-
    width/2 along the closing axis) lie within the box grown by ``margin``."""
    T = grasp.T_base_tcp
    if rule == "tcp":
        p = T[:3, 3]
        return bool(np.all(p > bbox_min) and np.all(p < bbox_max))
    tips = T[:3, 3] + np.outer([-0.5, 0.5], T[:3, 0]) * grasp.width
    # The predicted width is the closed opening, so the tips sit on the object's faces, i.e. on
    # the box's boundary: the margin keeps that from being a coin flip.
    return bool(np.all(tips >= bbox_min - margin) and np.all(tips <= bbox_max + margin))


class GraspSelector:
    """Chooses the grasp to execute from an update's detections, against ``scene_map``'s target
    box (and, with the hand check on, its TSDF); ``grasp_config`` is the motion a grasp must allow."""

    def __init__(self, config: SelectionConfig, scene_map: SceneMap, ik: PoseIK,
                 grasp_config: GraspExecutionConfig = GraspExecutionConfig()) -> None:
        truncation = scene_map.tsdf.truncation
        if config.map_collision_depth >= truncation:  # the TSDF knows nothing deeper
            raise ConfigError(f"map_collision_depth {config.map_collision_depth} m must be below the TSDF's "
                              f"truncation distance {truncation:.4f} m; try 0.015 (or 0 = off)")
        self.config = config
        self.map = scene_map
        self.ik = ik
        self.grasp_config = grasp_config
        self.hand = HandClearance(open_hand_points(), scene_map.tsdf.device) if config.map_collision_depth > 0 else None
        self._previous_plans: dict[tuple, GraspPlan] = {}  # (voxel, pose variant) -> plan, last select's
        self.table = TableClearance() if config.table_depth > 0 else None

    def reset(self) -> None:
        """Forget the last update's plans (a new episode)."""
        self._previous_plans = {}

    def on_target(self, grasp: Grasp) -> bool:
        """Whether ``grasp`` grasps the target, by ``grasp_on_target``'s rule."""
        return grasps_box(grasp, self.map.bbox_min, self.map.bbox_max, self.config.grasp_on_target,
                          self.config.bbox_margin)

    def target_rule(self) -> Callable[[Grasp], bool]:
        """:meth:`on_target` for the target box of now, kept when the map moves to another target."""
        return partial(grasps_box, bbox_min=self.map.bbox_min.copy(), bbox_max=self.map.bbox_max.copy(),
                       rule=self.config.grasp_on_target, margin=self.config.bbox_margin)

    def select(self, grasps: list[Grasp], q_seed: np.ndarray) -> PlannedGrasp | None:
        """The highest-quality grasp on the target whose whole motion has IK solutions.

        Not only the grasp pose: the pre-grasp, the straight approach (in one IK branch) and the
        lift must be reachable too (:func:`plan_grasp` without a collision check, which needs
        the scene), else the grasp could be chosen and then never executed; with the table check
        on, the approach may not run the arm into the table (:meth:`into_table`). Each grasp is tried
        as detected, with its fingers swapped, then with steeper approaches (:meth:`_poses`).
        With the hand check on, the joint path from ``q_seed`` to the pre-grasp may not take the
        open hand into the map (:meth:`path_blocked`); the straight approach is not checked, as
        in the authors' code (docs/protocol.md, "No motion plan, and the hand check"). The plans
        of the last call warm-start this one's IK (:meth:`_plan`).
        """
        plans: dict[tuple, GraspPlan] = {}  # this update's, the next one's warm starts
        chosen = None
        for grasp in grasps:
            chosen = self._executable(grasp, q_seed, plans) if self.on_target(grasp) else None
            if chosen is not None:
                break
        self._previous_plans = plans
        return chosen

    def _executable(self, grasp: Grasp, q_seed: np.ndarray, plans: dict[tuple, GraspPlan]) -> PlannedGrasp | None:
        """The first pose of ``grasp`` (:meth:`_poses`) with a motion plan that passes the hand
        check; the plans found go into ``plans``."""
        for variant, candidate in enumerate(self._poses(grasp.T_base_tcp)):
            plan = self._plan(candidate, q_seed, self._previous_plans.get((grasp.voxel, variant)))
            if plan is None:
                continue
            plans[grasp.voxel, variant] = plan
            if self.into_table(plan):
                continue
            if not self.path_blocked(q_seed, plan.to_pregrasp_q):
                # without the width filter a grasp may be predicted wider than the hand opens
                width = min(grasp.width, MAX_WIDTH)
                T_task_candidate = grasp.T_task_tcp @ invert(grasp.T_base_tcp) @ candidate
                return PlannedGrasp(T_task_candidate, candidate, width, grasp.quality, grasp.voxel, plan)
        return None

    def entered(self, grasp: PlannedGrasp, q_start: np.ndarray) -> PlannedGrasp:
        """``grasp`` to be executed from ``q_start``, with the entry of its plan
        (:func:`plan_entry`) where the arm can come in along the approach axis and, with the
        hand check on, the joint path through it keeps the open hand out of the map; else as
        it is, straight to the pre-grasp. Once per episode: the update's select chose the
        grasp by that straight path."""
        entry = plan_entry(self.ik, grasp.T_base_tcp, grasp.plan, self.grasp_config)
        if entry is None:
            return grasp
        entered = replace(grasp, plan=replace(grasp.plan, entry_q=entry))
        return grasp if self.path_blocked(q_start, entered.plan.to_pregrasp_q) else entered

    def _plan(self, candidate: np.ndarray, q_seed: np.ndarray, previous: GraspPlan | None) -> GraspPlan | None:
        """The motion plan of ``candidate``: re-solved from ``previous``, the plan of the same
        voxel and pose variant in the last update, where there is one (the map changes little
        between updates, so the best grasp and its joints mostly stay, and solving them afresh
        from ``q_seed`` costs a dozen IK steps); else, or if that fails, from ``q_seed``."""
        plan = replan_grasp(self.ik, candidate, previous, self.grasp_config) if previous is not None else None
        if plan is not None:
            return plan
        at_grasp = self.ik.solve(candidate, q_seed)
        # Seeding the motion with the grasp's own solution keeps it in that IK branch.
        return plan_grasp(self.ik, candidate, at_grasp.q, self.grasp_config) if at_grasp.reachable else None

    def into_table(self, plan: GraspPlan) -> bool:
        """With ``table_depth`` > 0: does the arm or open hand reach deeper than that below the
        table at a pose of the straight approach, the pre-grasp and the grasp included?"""
        return self.table is not None and self.table.depth(plan.approach_q) > self.config.table_depth

    def path_blocked(self, q_start: np.ndarray, waypoints: np.ndarray) -> bool:
        """With ``map_collision_depth`` > 0: does the open hand enter an observed object of the
        map on the joint path from ``q_start`` through the (M, 7) ``waypoints``, straight
        between each two, both ends included (the move :func:`execute_grasp` makes to the
        pre-grasp)?"""
        if self.hand is None:
            return False
        corners = np.vstack([q_start, waypoints])
        path = np.concatenate([site_path(self.ik.forward_batch, a, b) for a, b in zip(corners[:-1], corners[1:])])
        T_task_tcps = invert(self.map.T_base_task)[None] @ path
        tsdf = self.map.tsdf  # the live grids, read in place
        return self.hand.blocked(tsdf.values_wp, tsdf.weights_wp, tsdf.voxel_size, tsdf.truncation, T_task_tcps,
                                 self.config.map_collision_depth)

    def _poses(self, T_base_tcp: np.ndarray) -> Iterator[np.ndarray]:
        """The detected pose and its finger-swapped twin, then each turned steeper.

        Turning about the closing axis keeps the fingertips, i.e. the contacts VGN scored, and
        only tilts the approach: where the arm cannot reach the predicted approach (or its
        pre-grasp), a steeper one is often within reach, and where the hand check refuses it,
        a steeper one may clear the map (the camera mount makes the swapped twin differ there).
        :meth:`select` tries them in this order.
        """
        detected = [T_base_tcp, fingers_swapped(T_base_tcp)]
        yield from detected  # lazily: the turns are computed only when these fail
        previous = list(detected)
        for degrees in self.config.steeper_approaches_deg:  # the smallest change first
            for i, T in enumerate(detected):
                turned = steeper_approach(T, degrees)
                if approach_tilt(turned) < approach_tilt(previous[i]) - 1e-6:  # not when already at the steepest
                    yield turned
                    previous[i] = turned
