"""How many labelled grasps put today's open hand below the table top at their stored pose?

  .venv/bin/python scripts/labels_below_table.py DATA_DIR... [--shards N] [--depth M]

The open hand is the points filling its collision boxes (nbv_mj.policies.hand_path), placed at
each label's pose (task frame, whose z = 0 is the table top); a label counts when its lowest
point lies more than --depth (default 1 mm, the table check's) below the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, nargs="+", help="datagen folders")
    parser.add_argument("--shards", type=int, default=40, help="first N shards of each folder")
    parser.add_argument("--depth", type=float, default=0.001, help="m below the table top")
    args = parser.parse_args()
    from nbv_mj.errors import InputError
    from nbv_mj.policies.hand_path import open_hand_points
    from nbv_mj.training.dataset import read_shard, shard_paths

    points = open_hand_points()
    for folder in args.data:
        try:
            paths = shard_paths(folder)[:args.shards]
        except InputError as err:
            sys.exit(f"labels_below_table: {err}")
        if not paths:
            sys.exit(f"labels_below_table: {folder} holds no grasp shards; give a datagen folder")
        labels = below = positives = below_positive = 0
        for path in paths:
            shard = read_shard(path)
            R = Rotation.from_quat(shard["grasp_quaternion"]).as_matrix()
            lowest = np.einsum("nij,pj->npi", R, points)[:, :, 2].min(axis=1) + shard["grasp_position"][:, 2]
            deep, positive = lowest < -args.depth, shard["grasp_label"] == 1
            labels += len(deep)
            below += int(deep.sum())
            positives += int(positive.sum())
            below_positive += int((deep & positive).sum())
        print(f"{folder}: {labels} labels, {below} ({100 * below / max(labels, 1):.1f} %) with the open hand "
              f"below the table; of {positives} positives {below_positive} ({100 * below_positive / max(positives, 1):.1f} %)")


if __name__ == "__main__":
    main()
