"""What every policy shares: the task-frame TSDF around the target, VGN, and grasp selection."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import invert, make_pose
import torch

from nbv_mj.grasping.detection import VGN, DetectionConfig, surface_mask
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.kernels.tsdf import TSDFVolume
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.hand_clearance import hand_enters_map, site_path
from nbv_mj.robot.grasp_execution import MAX_WIDTH, GraspExecutionConfig, GraspPlan, approach_poses, plan_grasp
from nbv_mj.robot.ik import PoseIK
from nbv_mj.robot.interface import DepthFrame


def task_frame(bbox_min: np.ndarray, bbox_max: np.ndarray, config: PolicyConfig) -> np.ndarray:
    """T_base_task: the cube is centred on the box in x, y and its floor sits below the box."""
    centre = (np.asarray(bbox_min) + np.asarray(bbox_max)) / 2.0
    origin = [centre[0] - config.tsdf_size / 2, centre[1] - config.tsdf_size / 2,
              bbox_min[2] - config.task_floor_offset]
    return make_pose(np.eye(3), origin)


@dataclass
class SelectedGrasp:
    """The best grasp of an update with the kinematic plan that executes it."""

    grasp: Grasp
    plan: GraspPlan

    @property
    def q(self) -> np.ndarray:
        """Joint configuration at the grasp pose."""
        return self.plan.approach_q[-1]


class Perception:
    """TSDF fusion, VGN detection and target-grasp selection for one episode."""

    def __init__(self, config: PolicyConfig, vgn: VGN, ik: PoseIK,
                 grasp_config: GraspExecutionConfig = GraspExecutionConfig()) -> None:
        self.config = config
        self.vgn = vgn
        self.ik = ik
        self.grasp_config = grasp_config
        self.tsdf = TSDFVolume(config.tsdf_size, config.tsdf_resolution, device=config.device)
        if config.map_collision_depth >= self.tsdf.truncation:  # the TSDF knows nothing deeper
            raise ConfigError(f"map_collision_depth {config.map_collision_depth} m must be below the TSDF's "
                              f"truncation distance {self.tsdf.truncation:.4f} m; try 0.015 (or 0 = off)")
        widths = {} if config.width_filter else {"min_width": 0.0, "max_width": float("inf")}
        self.detection = DetectionConfig(threshold=config.detection_threshold, sigma=config.quality_sigma,
                                         nms_window=config.nms_window, **widths)
        self.T_base_task = np.eye(4)
        self.bbox_min = self.bbox_max = np.zeros(3)

    def reset(self, bbox_min: np.ndarray, bbox_max: np.ndarray) -> None:
        self.bbox_min, self.bbox_max = np.asarray(bbox_min, float), np.asarray(bbox_max, float)
        self.T_base_task = task_frame(self.bbox_min, self.bbox_max, self.config)
        self.tsdf.reset()

    @property
    def bbox_task(self) -> tuple[np.ndarray, np.ndarray]:
        t = self.T_base_task[:3, 3]
        return self.bbox_min - t, self.bbox_max - t

    def integrate(self, frame: DepthFrame) -> None:
        self.tsdf.integrate(frame.depth, frame.intrinsics, invert(self.T_base_task) @ frame.T_base_cam)

    def detect(self) -> tuple[list[Grasp], np.ndarray]:
        """VGN grasps (best first) and the smoothed quality grid of this update."""
        return self.vgn.detect_with_quality(self.tsdf.values, self.tsdf.weights, self.T_base_task,
                                            self.config.voxel_size, self.detection)

    def masked_quality(self, quality: np.ndarray) -> np.ndarray:
        """``quality`` with 0 outside VGN's surface mask of this update's TSDF (the quality the
        authors' stable-grasp test averages)."""
        mask = surface_mask(torch.from_numpy(np.array(self.tsdf.values)),
                            torch.from_numpy(np.array(self.tsdf.weights)), self.detection)
        return np.where(mask.numpy(), quality, 0.0)

    def on_target(self, grasp: Grasp) -> bool:
        """Whether ``grasp`` grasps the target, by ``grasp_on_target``'s rule."""
        if self.config.grasp_on_target == "tcp":  # the authors' code: strictly inside the box
            p = grasp.T_base_tcp[:3, 3]
            return bool(np.all(p > self.bbox_min) and np.all(p < self.bbox_max))
        return self.fingertips_in_box(grasp)

    def fingertips_in_box(self, grasp: Grasp) -> bool:
        """Both fingertips (TCP +- width/2 along the closing axis) lie inside the target box."""
        T = grasp.T_base_tcp
        tips = T[:3, 3] + np.outer([-0.5, 0.5], T[:3, 0]) * grasp.width
        # The predicted width is the closed opening, so the tips sit on the object's faces,
        # i.e. on the box's boundary: the margin keeps that from being a coin flip.
        m = self.config.bbox_margin
        return bool(np.all(tips >= self.bbox_min - m) and np.all(tips <= self.bbox_max + m))

    def select(self, grasps: list[Grasp], q_seed: np.ndarray) -> SelectedGrasp | None:
        """The highest-quality grasp on the target whose whole motion has IK solutions.

        Not only the grasp pose: the pre-grasp, the straight approach (in one IK branch) and the
        lift must be reachable too (:func:`plan_grasp` without a collision check, which needs
        the scene), else the grasp could be chosen and then never executed. Each grasp is tried
        as detected, with its fingers swapped, then with steeper approaches (:meth:`_poses`).
        With the hand check on, neither the approach nor the joint path from ``q_seed`` to the
        pre-grasp may take the open hand into the map (:meth:`hand_blocked`, :meth:`path_blocked`).
        """
        # the hand check reads this update's grids once (a copy on GPU), not once per candidate
        grids = (self.tsdf.values, self.tsdf.weights) if self.config.map_collision_depth > 0 else None
        for grasp in grasps:
            if not self.on_target(grasp):
                continue
            for candidate in self._poses(grasp.T_base_tcp):
                T_task_candidate = grasp.T_task_tcp @ invert(grasp.T_base_tcp) @ candidate
                if self.hand_blocked(T_task_candidate, grids):
                    continue
                at_grasp = self.ik.solve(candidate, q_seed)
                # Seeding the motion with the grasp's own solution keeps it in that IK branch.
                plan = plan_grasp(self.ik, candidate, at_grasp.q, self.grasp_config) \
                    if at_grasp.reachable else None
                if plan is not None and not self.path_blocked(q_seed, plan.pregrasp_q, grids):
                    # without the width filter a grasp may be predicted wider than the hand opens
                    width = min(grasp.width, MAX_WIDTH)
                    chosen = Grasp(T_task_candidate, candidate, width, grasp.quality, grasp.voxel)
                    return SelectedGrasp(chosen, plan)
        return None

    def hand_blocked(self, T_task_tcp: np.ndarray, grids: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
        """With ``map_collision_depth`` > 0: does the open hand enter the observed map on the approach?

        ``grids``: the TSDF's ``(values, weights)`` if already read; default read them now.
        """
        depth = self.config.map_collision_depth
        if depth <= 0:
            return False
        g = self.grasp_config
        return self._enters_map(approach_poses(T_task_tcp, g.pregrasp_offset, g.approach_steps), grids)

    def path_blocked(self, q_start: np.ndarray, q_pregrasp: np.ndarray,
                     grids: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
        """With the hand check on: does the open hand enter the map on the straight joint path
        from ``q_start`` to the pre-grasp (the move :func:`execute_grasp` makes)?"""
        if self.config.map_collision_depth <= 0:
            return False
        T_base_tcps = site_path(self.ik.forward, q_start, q_pregrasp)
        return self._enters_map(invert(self.T_base_task)[None] @ T_base_tcps, grids)

    def _enters_map(self, T_task_tcps: np.ndarray, grids: tuple[np.ndarray, np.ndarray] | None) -> bool:
        values, weights = grids if grids is not None else (self.tsdf.values, self.tsdf.weights)
        return hand_enters_map(values, weights, self.config.voxel_size, self.tsdf.truncation, T_task_tcps,
                               self.config.map_collision_depth, unknown_blocks=self.config.map_unknown_blocks)

    def _poses(self, T_base_tcp: np.ndarray) -> Iterator[np.ndarray]:
        """The detected pose and its finger-swapped twin, then each turned steeper.

        Turning about the closing axis keeps the fingertips, i.e. the contacts VGN scored, and
        only tilts the approach: where the arm cannot reach the predicted approach (or its
        pre-grasp), a steeper one is often within reach, and where the hand check refuses it,
        a steeper one may clear the map. :meth:`select` tries them in this order.
        """
        detected = [T_base_tcp, flipped(T_base_tcp)]
        yield from detected  # lazily: the turns are computed only when these fail
        previous = list(detected)
        for degrees in self.config.steeper_approaches_deg:  # the smallest change first
            for i, T in enumerate(detected):
                turned = steeper(T, degrees)
                if approach_tilt(turned) < approach_tilt(previous[i]) - 1e-6:  # not when already at the steepest
                    yield turned
                    previous[i] = turned


def steeper(T: np.ndarray, degrees: float) -> np.ndarray:
    """``T`` turned about its closing (x) axis by up to ``degrees``, the way that points its
    approach (z) further down, stopping at the steepest approach that axis allows."""
    # After a turn by a, the approach's world z is cos(a) T[2, 2] - sin(a) T[2, 1], which is
    # lowest at a = atan2(T[2, 1], -T[2, 2]).
    limit = np.radians(degrees)
    a = float(np.clip(np.arctan2(T[2, 1], -T[2, 2]), -limit, limit))
    c, s = np.cos(a), np.sin(a)
    return T @ make_pose(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))


def approach_tilt(T: np.ndarray) -> float:
    """Angle (rad) between the approach axis and straight down."""
    return float(np.arccos(np.clip(-T[2, 2], -1.0, 1.0)))


def flipped(T: np.ndarray) -> np.ndarray:
    """The same parallel-jaw grasp rotated by pi about its approach axis (the fingers are
    symmetric; the camera mount is not, so the hand check looks at each rotation)."""
    return T @ make_pose(np.diag([-1.0, -1.0, 1.0]), np.zeros(3))


class StageTimer:
    """Wall-clock milliseconds per named stage of one policy update."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._t0 = time.perf_counter()
        self._last = self._t0

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self._last) * 1e3
        self._last = now

    def finish(self) -> dict[str, float]:
        self.ms["total"] = (time.perf_counter() - self._t0) * 1e3
        return self.ms
