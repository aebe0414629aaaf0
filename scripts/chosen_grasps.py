"""How sideways and how low are the grasps a run's policy chose? Reruns the first trials of an
`nbv-mj run` file on packed scenes and reports the chosen grasps' tilt and height.

  MUJOCO_GL=egl .venv/bin/python scripts/chosen_grasps.py RUN.jsonl [--trials N]

A grasp is sideways past 60 degrees from straight down and low with its TCP under 6 cm (the
classes of scripts/label_geometry.py); each class's SR is over the trials that grasped.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _rerun import check_same_world, fail, read_run

TOOL = "chosen_grasps"
SIDEWAYS_DEG, LOW = 60.0, 0.06


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_file", type=Path)
    parser.add_argument("--trials", type=int, default=400, help="the first N trials of the file")
    args = parser.parse_args()
    if not args.run_file.is_file():
        fail(TOOL, f"{args.run_file}: no such file")
    header, records = read_run(TOOL, args.run_file)
    if header["scene"] != "packed":
        fail(TOOL, f"{args.run_file}: a {header['scene']} run; give a packed one")
    import torch

    from nbv_mj.experiments.protocol import AcceptanceCounter
    from nbv_mj.experiments.trial import run_posed_trial
    from nbv_mj.grasping.detection import VGN
    from nbv_mj.policies.config import PolicyConfig
    from nbv_mj.policies.loop import EpisodeObserver

    check_same_world(TOOL, header, args.run_file)
    torch.set_num_threads(1)
    config, vgn = PolicyConfig.from_dict(header["config"]), VGN(header["checkpoint"], device="cpu")

    class Chosen(EpisodeObserver):
        pose = None

        def updated(self, frame, decision) -> None:
            if decision.action == "grasp":
                self.pose = decision.grasp.T_base_tcp

    rows = []
    for record in sorted(records, key=lambda r: r["trial"])[:args.trials]:
        seen = Chosen()
        posed = run_posed_trial(header["protocol"], "packed", header["objects"], record["seed"], header["policy"],
                                config, vgn, AcceptanceCounter(), seen)
        if seen.pose is not None:
            tilt = float(np.degrees(np.arccos(np.clip(-seen.pose[2, 2], -1.0, 1.0))))
            rows.append((tilt, float(seen.pose[2, 3]), posed.result.outcome == "succeeded"))
    if not rows:
        fail(TOOL, f"{args.run_file}: no trial among the first {args.trials} grasped")
    tilt, z, ok = (np.array(c) for c in zip(*rows))
    low = (tilt > SIDEWAYS_DEG) & (z < LOW)
    print(f"{args.run_file}: {len(rows)} grasps; median tilt {np.median(tilt):.1f} deg; sideways "
          f"{100 * np.mean(tilt > SIDEWAYS_DEG):.1f} %; low and sideways {100 * low.mean():.1f} % "
          f"(SR {100 * ok[low].mean() if low.any() else float('nan'):.1f} %, the others {100 * ok[~low].mean():.1f} %)")


if __name__ == "__main__":
    main()
