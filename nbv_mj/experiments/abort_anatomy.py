"""The anatomy of an abort (issue 29, item 7): why a scene the reference validity check accepts
(a target grasp at 0.9 from four 45-degree views) ends without a grasp on the target.

A trial is rerun as ``run`` poses it (:func:`~nbv_mj.experiments.trial.run_posed_trial`) with
an :class:`AbortObserver`, which learns everything from the episode's observer hook and each
decision's :class:`~nbv_mj.policies.policy.UpdateTrace`. Afterwards the same detector is run on
crossed reconstructions, to separate the views from the cube they are fused into:

- the check's 4 views or the policy's fused frames,
- fused into the check's workspace cube, the policy's target-centred cube, or the target-centred
  cube moved onto the workspace cube's voxel lattice.

A diagnostic: nothing in the policy or the world changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import numpy as np

from nbv_mj.experiments.protocol import (
    AcceptanceCounter,
    ValidityCheck,
    check_frames,
    check_task_frame,
    draw_reference_scene,
    reference_world,
)
from nbv_mj.experiments.trial import run_posed_trial
from nbv_mj.geometry import make_pose
from nbv_mj.grasping.detection import VGN, Detection
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.kernels.tsdf import TSDFVolume
from nbv_mj.policies.config import PolicyConfig, SelectionConfig
from nbv_mj.policies.loop import EpisodeObserver, EpisodeResult
from nbv_mj.policies.policy import Decision, SearchStart
from nbv_mj.policies.scene_map import task_frame
from nbv_mj.policies.selection import grasps_box
from nbv_mj.robot.interface import DepthFrame, Robot
from nbv_mj.sim.object_sets import load_object_set

_WHOLE_GRID = (slice(None), slice(None), slice(None))
FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # of the way from the check's cube to the policy's, whole voxels
SHIFTS = range(-4, 4, 2)  # whole voxels, in x and y: 16 placements over one period of the 8-voxel stride


def _max(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None and np.isfinite(v)]
    return round(max(kept), 4) if kept else None


def episode_best(updates: list[dict]) -> dict[str, float | None]:
    """The highest of each of :class:`AbortObserver`'s per-update qualities over an episode."""
    return {k: _max([x[k] for x in updates]) for k in ("box", "on_target", "detected", "selected")}


@dataclass
class AbortObserver(EpisodeObserver):
    """Records, per detecting update, the target's quality before and after each filter, and
    keeps the fused frames and the last map.

    Per update: ``box`` the highest smoothed quality in the target box (no filter); ``on_target``
    the best grasp with its TCP strictly in the box at any quality (the on-target test);
    ``detected`` the best on-target grasp among the detections above the threshold after NMS (the
    validity check's own test); ``selected`` the grasp the policy kept after IK and the hand sweep.
    """

    selection: SelectionConfig  # the run's on-target rule
    start: SearchStart | None = None
    updates: list[dict] = field(default_factory=list)
    frames: list[DepthFrame] = field(default_factory=list)  # the frames the policy fused
    final_map: tuple[np.ndarray, np.ndarray] | None = None
    result: EpisodeResult | None = None

    def started(self, robot: Robot, start: SearchStart) -> None:
        self.start = start

    def on_target(self, grasp) -> bool:
        """The run's on-target rule, against this episode's target box."""
        return grasps_box(grasp, self.start.bbox_min, self.start.bbox_max, self.selection.grasp_on_target,
                          self.selection.bbox_margin)

    def updated(self, frame: DepthFrame, decision: Decision) -> None:
        trace = decision.trace
        if trace is None:  # nothing fused (top-view on its way, or a stop before the frame)
            return
        self.frames.append(frame)
        self.final_map = trace.copy_map()
        best = trace.best_target
        detected = [g.quality for g in trace.grasps if self.on_target(g)]
        self.updates.append({"box": trace.target_quality, "on_target": best.quality if best else None,
                             "detected": max(detected) if detected else None,
                             "selected": decision.grasp.quality if decision.grasp is not None else None})

    def finished(self, result: EpisodeResult, decision: Decision | None) -> None:
        self.result = result


def target_qualities(vgn: VGN, tsdf: TSDFVolume | tuple[np.ndarray, np.ndarray], T_base_task: np.ndarray,
                     config: PolicyConfig, on_target) -> dict[str, float | None]:
    """The detector on one reconstruction: ``detected`` the best on-target grasp above the
    threshold after NMS (the check's accept test), ``on_target`` the best at any quality."""
    values, weights = (tsdf.values, tsdf.weights) if isinstance(tsdf, TSDFVolume) else tsdf
    detection = vgn.detect_with_quality(values, weights, T_base_task, config.voxel_size, config.detection)
    return detection_qualities(detection, on_target)


def detection_qualities(detection: Detection, on_target) -> dict[str, float | None]:
    """:func:`target_qualities` of a detection already made."""
    detected = [g.quality for g in detection.grasps if on_target(g)]
    best = best_target_grasp(detection, on_target)
    return {"detected": _max(detected), "on_target": round(best.quality, 4) if best else None}


def best_target_grasp(detection: Detection, on_target) -> Grasp | None:
    """The best on-target grasp of ``detection`` anywhere in the grid, at any quality."""
    return detection.best_where(on_target, _WHOLE_GRID)


def fused(frames: list[DepthFrame], T_base_task: np.ndarray, config: PolicyConfig) -> TSDFVolume:
    """A fresh TSDF of the policy's cube size and resolution at ``T_base_task`` from ``frames``."""
    tsdf = TSDFVolume(config.tsdf_size, config.tsdf_resolution, device="cpu")
    T_task_base = np.linalg.inv(T_base_task)
    for frame in frames:
        tsdf.integrate(frame.depth, frame.intrinsics, T_task_base @ frame.T_base_cam)
    return tsdf


def snapped(T_base_task: np.ndarray, lattice: np.ndarray, voxel_size: float) -> np.ndarray:
    """``T_base_task`` moved to the nearest origin on the voxel lattice through ``lattice``."""
    origin = lattice + np.round((T_base_task[:3, 3] - lattice) / voxel_size) * voxel_size
    return make_pose(np.eye(3), origin)


def shifted_qualities(vgn: VGN, frames: list[DepthFrame], T_base_task: np.ndarray, config: PolicyConfig,
                      on_target, shifts: range = SHIFTS) -> dict:
    """The detector on ``frames`` fused into the cube at ``T_base_task`` moved by each whole-voxel
    (dx, dy) of ``shifts``: how much the target's quality owes to where the cube lies (VGN's three
    stride-2 convolutions repeat only every 8 voxels). ``accepted`` the share of placements with
    a target grasp >= the threshold (the check's test), ``on_target`` min / median / max."""
    found, best = [], []
    for dx in shifts:
        for dy in shifts:
            T = T_base_task.copy()
            T[:2, 3] += np.array([dx, dy]) * config.voxel_size
            q = target_qualities(vgn, fused(frames, T, config), T, config, on_target)
            found.append(q["detected"] is not None)
            best.append(q["on_target"] or 0.0)
    return {"accepted": round(float(np.mean(found)), 4),
            "on_target": [round(float(f(best)), 4) for f in (np.min, np.median, np.max)]}


def on_target_test(bbox_min: np.ndarray, bbox_max: np.ndarray, config: PolicyConfig):
    """The policy's on-target test of a grasp, for a target box (``grasps_box`` with the
    selection's rule and margin)."""
    return partial(grasps_box, bbox_min=bbox_min, bbox_max=bbox_max, rule=config.selection.grasp_on_target,
                   margin=config.selection.bbox_margin)


def scene_check(seed: int, config: PolicyConfig, vgn: VGN, objects: str,
                check: ValidityCheck = ValidityCheck()) -> dict:
    """The validity check's reconstruction of the scene a reference trial of ``seed`` poses, in
    its workspace cube, in the policy's target-centred cube and under whole-voxel shifts."""
    drawn = draw_reference_scene(seed, objects, vgn, AcceptanceCounter())
    sim = reference_world(drawn.scene, drawn.models)
    lo, hi = sim.object_bbox(drawn.scene.target)
    on_target = on_target_test(lo, hi, config)
    frames, T_ws = check_frames(sim, check), check_task_frame(check)
    T_target = task_frame(lo, hi, config.tsdf_size, config.task_floor_offset)
    return {"seed": seed, "target": drawn.scene.target,
            "workspace": target_qualities(vgn, fused(frames, T_ws, config), T_ws, config, on_target),
            "target_cube": target_qualities(vgn, fused(frames, T_target, config), T_target, config, on_target),
            "workspace_shifted": shifted_qualities(vgn, frames, T_ws, config, on_target),
            "toward_target": {str(f): target_qualities(vgn, fused(frames, T, config), T, config, on_target)
                              for f, T in zip(FRACTIONS, toward(T_ws, T_target, config.voxel_size))},
            "target_cube_offset_voxels": np.round((T_target[:3, 3] - T_ws[:3, 3]) / config.voxel_size, 2).tolist()}


def toward(T_from: np.ndarray, T_to: np.ndarray, voxel_size: float,
           fractions: tuple[float, ...] | None = None) -> list[np.ndarray]:
    """Cubes part of the way from ``T_from`` to ``T_to`` in x and y, in whole voxels (z and the
    lattice stay ``T_from``'s): does the quality fall with the distance from the check's cube?"""
    steps = np.round((T_to[:2, 3] - T_from[:2, 3]) / voxel_size)
    out = []
    for f in fractions or FRACTIONS:
        T = T_from.copy()
        T[:2, 3] += np.round(f * steps) * voxel_size
        out.append(T)
    return out


def view_angles(frames: list[DepthFrame], centre: np.ndarray) -> list[list[float]]:
    """[polar from vertical (deg), azimuth (deg), distance (m)] of each frame's camera about ``centre``."""
    rows = []
    for frame in frames:
        d = frame.T_base_cam[:3, 3] - centre
        r = float(np.linalg.norm(d))
        rows.append([round(float(np.degrees(np.arccos(d[2] / r))), 1),
                     round(float(np.degrees(np.arctan2(d[1], d[0]))), 1), round(r, 3)])
    return rows


def anatomy(seed: int, policy: str, config: PolicyConfig, vgn: VGN, objects: str,
            check: ValidityCheck = ValidityCheck()) -> dict:
    """Rerun the reference trial of ``seed`` and dissect it (the row of docs/results/aborts.md)."""
    obs = AbortObserver(config.selection)
    posed = run_posed_trial("reference", "packed", objects, seed, policy, config, vgn, AcceptanceCounter(), obs)
    start, result, on_target = obs.start, obs.result, obs.on_target
    sim = reference_world(posed.scene, {m.name: m for m in load_object_set(objects)})
    # The check tests the TCP against the object's box in its world, the policy in the episode's.
    lo, hi = sim.object_bbox(result.target)
    box_gap = float(max(np.abs(lo - start.bbox_min).max(), np.abs(hi - start.bbox_max).max()))
    views_4 = check_frames(sim, check)
    T_ws, T_target = check_task_frame(check), start.T_base_task
    T_aligned = snapped(T_target, T_ws[:3, 3], config.voxel_size)
    cube = {"workspace": T_ws, "target": T_target, "target_on_workspace_lattice": T_aligned}
    quality = {}
    for views_name, frames in (("check_views", views_4), ("policy_views", obs.frames)):
        for cube_name, T in cube.items():
            quality[f"{views_name}/{cube_name}"] = target_qualities(vgn, fused(frames, T, config), T, config,
                                                                    on_target)
    quality["policy_final_map"] = target_qualities(vgn, obs.final_map, T_target, config, on_target)
    quality["check_views/workspace_shifted"] = shifted_qualities(vgn, views_4, T_ws, config, on_target)
    quality["policy_views/workspace_shifted"] = shifted_qualities(vgn, obs.frames, T_ws, config, on_target)
    u = obs.updates
    centre = (start.bbox_min + start.bbox_max) / 2.0
    return {
        "seed": seed, "policy": policy, "target": result.target, "outcome": result.outcome,
        "reason": result.reason, "draws": posed.draws, "views": result.views, "updates": result.updates,
        "episode_best": episode_best(u),
        "updates_with": {k: sum(x[k] is not None and x[k] >= config.detection.threshold for x in u)
                         for k in ("box", "on_target", "detected", "selected")},
        "last_update": {k: (round(u[-1][k], 4) if u and u[-1][k] is not None else None)
                        for k in ("box", "on_target", "detected", "selected")},
        "quality": quality,
        "box_difference_mm": round(box_gap * 1e3, 3),
        "target_cube_offset_mm": np.round((T_target[:3, 3] - T_ws[:3, 3]) * 1e3 % (config.voxel_size * 1e3),
                                          2).tolist(),
        "view_angles": view_angles(obs.frames, centre),
        "check_view_angles": view_angles(views_4, centre),
    }
