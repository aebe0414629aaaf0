"""Datagen labels against the arm executing the same grasps (nbv_mj.training.execution_agreement).

    .venv/bin/python scripts/execution_agreement.py --scenes 20 --grasps 16 \
        --out docs/results/labels/execution_agreement.json

Runs packed scenes of vgn:packed/train and pile scenes of vgn:pile/train; the per-grasp rows go
to OUT's folder as execution_agreement_{packed,pile}[_perturbed].jsonl (resumed scene by scene).
With --perturb the arm executes each grasp at a fresh 2 mm / 2 deg perturbation of its pose.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from nbv_mj.errors import NbvError


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=20, help="scenes of each kind")
    ap.add_argument("--grasps", type=int, default=16, help="labelled grasps sampled per scene")
    ap.add_argument("--grasps-per-scene", type=int, default=40, help="datagen's labels per scene")
    ap.add_argument("--seed", type=int, default=0, help="datagen run seed")
    ap.add_argument("--kinds", default="packed,pile")
    ap.add_argument("--perturb", action="store_true",
                    help="the arm executes each grasp at a fresh 2 mm / 2 deg perturbation of its pose")
    ap.add_argument("--physics", default="", help="changes to the default physics (name=value items, as --set takes them)")
    ap.add_argument("--robust-hold-share", type=float, default=None,
                    help="share of datagen's perturbed re-trials that must succeed for a positive "
                         "(default: datagen's)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    hold = {} if args.robust_hold_share is None else {"hold_share": args.robust_hold_share}  # else datagen's
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nbv_mj.configs import with_overrides
    from nbv_mj.physics import PhysicsConfig
    from nbv_mj.training.datagen import DatagenConfig
    from nbv_mj.training.execution_agreement import agreement_summary, run_agreement
    from nbv_mj.training.robust_labels import Perturbation

    summary = {"command": " ".join(["scripts/execution_agreement.py", *sys.argv[1:]])}
    try:
        rows = []
        for kind in args.kinds.split(","):
            config = DatagenConfig(scene=kind, objects=f"vgn:{kind}/train", seed=args.seed,
                                   grasps_per_scene=args.grasps_per_scene, progress=False,
                                   physics=with_overrides(PhysicsConfig(), args.physics.split()),
                                   robust=Perturbation(**hold))
            suffix = "_perturbed" if args.perturb else ""
            part = run_agreement(config, args.scenes, args.grasps,
                                 args.out.parent / f"execution_agreement_{kind}{suffix}.jsonl",
                                 perturbation=Perturbation() if args.perturb else None)
            summary[kind] = agreement_summary(part)
            rows += part
        summary.update(agreement_summary(rows), physics=config.physics.params(),
                       physics_sha256=config.physics.sha256(),
                       robust_labels=None if config.robust is None else vars(config.robust))
    except NbvError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "physics"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
