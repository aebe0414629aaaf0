"""Where labelled grasps put the hand: below the table top, and low and sideways.

  .venv/bin/python scripts/label_geometry.py DATA_DIR... [--shards N] [--depth M]

For each datagen folder (its first --shards shards):
- the labels whose open hand (the points filling its collision boxes,
  nbv_mj.policies.hand_path, today's hand) lies more than --depth (default 1 mm, the table
  check's) below the table top at the stored pose, and how many of the positives do;
- the success rate of the sideways grasps low on an object (approach more than 60 degrees from
  straight down, TCP less than 6 cm above the table), against all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

SIDEWAYS_DEG = 60.0
LOW = 0.06  # m


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / max(whole, 1):.1f} %"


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
            sys.exit(f"label_geometry: {err}")
        if not paths:
            sys.exit(f"label_geometry: {folder} holds no grasp shards; give a datagen folder")
        below, positive, sideways_low = [], [], []
        for path in paths:
            shard = read_shard(path)
            R = Rotation.from_quat(shard["grasp_quaternion"]).as_matrix()
            z = shard["grasp_position"][:, 2]
            lowest = np.einsum("nij,pj->npi", R, points)[:, :, 2].min(axis=1) + z
            tilt = np.degrees(np.arccos(np.clip(-R[:, 2, 2], -1.0, 1.0)))
            below.append(lowest < -args.depth)
            positive.append(shard["grasp_label"] == 1)
            sideways_low.append((tilt > SIDEWAYS_DEG) & (z < LOW))
        b, p, s = (np.concatenate(x) for x in (below, positive, sideways_low))
        print(f"{folder}: {len(p)} labels, {_pct(p.sum(), len(p))} positive; open hand below the table: "
              f"{_pct(b.sum(), len(p))} of the labels, {_pct((b & p).sum(), p.sum())} of the positives; "
              f"low sideways grasps: {_pct(s.sum(), len(p))} of the labels, {_pct((s & p).sum(), s.sum())} succeed")


if __name__ == "__main__":
    main()
