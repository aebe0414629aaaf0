"""Repeat datagen's physics grasp trials, exactly and perturbed (nbv_mj.training.label_repeatability).

    .venv/bin/python scripts/label_repeatability.py --scene packed --objects vgn:packed/train@heldout \
        --scenes 20 --out docs/results/vgn_objects/labels/repeatability_packed_heldout.json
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
    ap.add_argument("--scene", choices=("packed", "pile"), default="packed")
    ap.add_argument("--objects", default="vgn:packed/train@heldout")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=4, help="perturbed trials per grasp")
    ap.add_argument("--shift-mm", type=float, default=2.0, help="position noise, standard deviation per axis")
    ap.add_argument("--turn-deg", type=float, default=2.0, help="rotation noise, standard deviation")
    ap.add_argument("--seed", type=int, default=0, help="datagen run seed (0: the committed held-out data)")
    ap.add_argument("--physics", default="", help="changes to the default physics, e.g. "
                    "'cone=elliptic impratio=10 lift_time=1' (name=value items, as --set takes them)")
    ap.add_argument("--robust-repeats", type=int, default=4,
                    help="datagen's perturbed re-trials of a success (0: one trial per candidate)")
    ap.add_argument("--robust-hold-share", type=float, default=None,
                    help="share of those re-trials that must succeed for a positive (default: datagen's)")
    ap.add_argument("--tsdf", choices=("warp", "numpy"), default="warp", help="TSDF backend (numpy: no Warp)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    hold = {} if args.robust_hold_share is None else {"hold_share": args.robust_hold_share}  # else datagen's
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nbv_mj.configs import with_overrides
    from nbv_mj.physics import PhysicsConfig
    from nbv_mj.training.datagen import DatagenConfig
    from nbv_mj.training.label_repeatability import Perturbation, label_repeatability

    try:
        config = DatagenConfig(scene=args.scene, objects=args.objects, seed=args.seed,
                               out=str(args.out.parent), progress=False, tsdf_backend=args.tsdf,
                               physics=with_overrides(PhysicsConfig(), args.physics.split()),
                               robust=(Perturbation(repeats=args.robust_repeats, **hold)
                                       if args.robust_repeats else None))
        summary = label_repeatability(config, args.scenes,
                                      Perturbation(args.shift_mm / 1000, args.turn_deg, args.repeats))
    except NbvError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
