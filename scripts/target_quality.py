"""How close does VGN come to a grasp on the target? The best smoothed quality in its box.

Runs seeded episodes of a policy (the trials of ``nbv-mj run`` with the same scene and seed)
and records, at the policy's last grasp detection, the highest Gaussian-smoothed VGN quality
(the grid that detection itself returns) over the surface-mask voxels inside the target's box:
the number the policies' detection threshold (``PolicyConfig.detection_threshold``) is
compared with, before non-maximum suppression and the fingertip and IK filters. It also
describes the best detected grasp whose fingertips lie in the box, at that last selection: its
quality, its approach's tilt from straight down, and which part of its motion has no IK
solution (``grasp``, ``pre-grasp``, ``approach``, ``branch`` or ``lift``; ``-`` when it has a
plan), and how far the camera of the last fused frame was from the box centre.

    MUJOCO_GL=egl .venv/bin/python scripts/target_quality.py --policy top-trajectory \
        --scene assets/scenes/generated/d_bowl_on_side.yaml --trials 5
"""

from __future__ import annotations

import numpy as np
import torch
from seeded_episodes import episode_parser, seeded_episodes

from nbv_mj.grasping.detection import surface_mask
from nbv_mj.grasping.grasp import Grasp
from nbv_mj.geometry import approach_tilt, fingers_swapped
from nbv_mj.policies.policy import Policy
from nbv_mj.policies.scene_map import SceneMap
from nbv_mj.policies.selection import GraspSelector
from nbv_mj.robot.grasp_execution import grasp_plan_failure


def best_quality_in_box(policy: Policy, smoothed: np.ndarray) -> float:
    """Highest of ``smoothed`` (the update's smoothed quality grid) over the surface-mask voxels
    whose centres lie in the target box."""
    values, weights = (torch.from_numpy(np.array(a, dtype=np.float32))
                       for a in (policy.map.tsdf.values, policy.map.tsdf.weights))
    mask = surface_mask(values, weights, policy.detection).numpy()
    n = policy.config.tsdf_resolution
    centres = (np.indices((n, n, n)).transpose(1, 2, 3, 0) + 0.5) * policy.config.voxel_size
    lo, hi = policy.map.bbox_task
    in_box = np.all((centres >= lo) & (centres <= hi), axis=-1) & mask
    return float(smoothed[in_box].max(initial=0.0))


def unreachable_part(selector: GraspSelector, grasp: Grasp, q_seed: np.ndarray) -> str:
    """Why ``grasp`` has no motion plan, as :meth:`GraspSelector.select` plans it, for the detected
    pose and its finger-swapped twin (``grasp/pre-grasp``: one per order; ``grasp`` = the pose
    itself has no IK solution, else :func:`grasp_plan_failure`), or ``-`` when one has a whole
    plan; the steeper turns select also tries are not looked at."""
    parts = []
    for T in (grasp.T_base_tcp, fingers_swapped(grasp.T_base_tcp)):
        at_grasp = selector.ik.solve(T, q_seed)
        part = grasp_plan_failure(selector.ik, T, at_grasp.q, selector.grasp_config) \
            if at_grasp.reachable else "grasp"
        if part is None:
            return "-"
        parts.append(part)
    return "/".join(parts)


def main() -> None:
    args = episode_parser(__doc__.split("\n")[0], trials=10).parse_args()
    last: dict[str, float | str] = {}
    detect, integrate = Policy._detect_best, SceneMap.integrate

    def recording_detect(self, q, timer):
        best, smoothed = detect(self, q, timer)
        last["quality"] = best_quality_in_box(self, smoothed)
        return best, smoothed

    def recording_integrate(self, frame):
        last["camera_m"] = float(np.linalg.norm(frame.T_base_cam[:3, 3] - (self.bbox_min + self.bbox_max) / 2))
        integrate(self, frame)

    select = GraspSelector.select

    def recording_select(self, grasps, q_seed):
        on_target = [g for g in grasps if self.fingertips_in_box(g)]
        if on_target:
            g = on_target[0]
            tilt = np.degrees(approach_tilt(g.T_base_tcp))
            last["grasp"] = (f"best grasp on the target {g.quality:.2f}, tilted {tilt:.0f} deg, "
                             f"unreachable: {unreachable_part(self, g, q_seed)}")
        else:
            last["grasp"] = "no grasp on the target above the threshold"
        return select(self, grasps, q_seed)

    Policy._detect_best = recording_detect  # every policy detects through Policy._detect_best
    GraspSelector.select = recording_select
    SceneMap.integrate = recording_integrate
    values = []
    for t, config, result in seeded_episodes(args):
        values.append(last.pop("quality", float("nan")))
        print(f"trial {t}: target {result.target}, {result.outcome}, best smoothed quality in its box "
              f"{values[-1]:.3f} (detection threshold {config.detection_threshold}); "
              f"{last.pop('grasp', '')}; camera {last.pop('camera_m', float('nan')):.2f} m from the box centre")
    print(f"median {np.nanmedian(values):.3f}, range {np.nanmin(values):.3f}-{np.nanmax(values):.3f}")


if __name__ == "__main__":
    main()
