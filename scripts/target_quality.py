"""How close does VGN come to a grasp on the target? The best smoothed quality in its box.

Runs seeded episodes of a policy (the trials of ``nbv-mj run`` with the same scene and seed)
and records, at the policy's last grasp detection, the highest Gaussian-smoothed VGN quality
(the grid that detection itself returns) over the surface-mask voxels inside the target's box:
the number the policies' detection threshold (``PolicyConfig.detection_threshold``) is
compared with, before non-maximum suppression and the fingertip and IK filters.

    MUJOCO_GL=egl .venv/bin/python scripts/target_quality.py --policy top-trajectory \
        --scene assets/scenes/d_bowl_on_side.yaml --trials 5
"""

from __future__ import annotations

import numpy as np
import torch
from seeded_episodes import episode_parser, seeded_episodes

from nbv_mj.grasping.detection import surface_mask
from nbv_mj.policies.perception import Perception


def best_quality_in_box(perception: Perception, smoothed: np.ndarray) -> float:
    """Highest of ``smoothed`` (the update's smoothed quality grid) over the surface-mask voxels
    whose centres lie in the target box."""
    values, weights = (torch.from_numpy(np.array(a, dtype=np.float32))
                       for a in (perception.tsdf.values, perception.tsdf.weights))
    mask = surface_mask(values, weights, perception.detection).numpy()
    n = perception.config.tsdf_resolution
    centres = (np.indices((n, n, n)).transpose(1, 2, 3, 0) + 0.5) * perception.config.voxel_size
    lo, hi = perception.bbox_task
    in_box = np.all((centres >= lo) & (centres <= hi), axis=-1) & mask
    return float(smoothed[in_box].max(initial=0.0))


def main() -> None:
    args = episode_parser(__doc__.split("\n")[0], trials=10).parse_args()
    last: dict[str, float] = {}
    detect = Perception.detect

    def recording_detect(self):
        grasps, smoothed = detect(self)
        last["quality"] = best_quality_in_box(self, smoothed)
        return grasps, smoothed

    Perception.detect = recording_detect  # every policy detects through Perception.detect
    values = []
    for t, config, result in seeded_episodes(args):
        values.append(last.pop("quality", float("nan")))
        print(f"trial {t}: target {result.target}, {result.outcome}, best smoothed quality in its box "
              f"{values[-1]:.3f} (detection threshold {config.detection_threshold})")
    print(f"median {np.nanmedian(values):.3f}, range {np.nanmin(values):.3f}-{np.nanmax(values):.3f}")


if __name__ == "__main__":
    main()
