"""Compare VGN checkpoints on held-out grasp data (every scene of the folders, balanced).

Per checkpoint: loss, accuracy, precision and recall of the smoothed quality at 0.5 (as
``nbv-mj train`` logs them), the share above 0.9 and its precision, and the recall of the
positives whose approach is tilted more than 40 deg from straight down (rim pinches).

    python scripts/heldout_vgn.py CHECKPOINT... --data DATA_DIR...
"""

from __future__ import annotations

import argparse
import json

import torch

from nbv_mj.grasping.checkpoint import load_checkpoint
from nbv_mj.grasping.dataset import GraspDataset, load_shards
from nbv_mj.grasping.network import FoldedVGN, resolve_device
from nbv_mj.grasping.train import head_outputs, vgn_loss


def tilt_deg(quaternion: torch.Tensor) -> torch.Tensor:
    """Angle between each grasp's approach (TCP z) and straight down, degrees (xyzw input)."""
    x, y = quaternion[..., 0], quaternion[..., 1]
    approach_z = 1 - 2 * (x * x + y * y)  # R[2, 2]
    return torch.rad2deg(torch.arccos((-approach_z).clamp(-1, 1)))


def evaluate(path: str, data: GraspDataset, device: torch.device) -> dict:
    net, _ = load_checkpoint(path, device)
    fast = FoldedVGN(net.eval())
    rows = {"loss": [], "q": [], "label": [], "tilt": []}
    with torch.inference_mode():
        for batch in data.batches(16, device, False):
            if not len(batch["label"]):
                continue
            raw = head_outputs(fast, batch, 1.0)
            rows["loss"].append(vgn_loss(raw, batch["label"], batch["quaternion"], batch["width"])[1])
            rows["q"].append(torch.sigmoid(raw[:, 0]))
            rows["label"].append(batch["label"])
            rows["tilt"].append(tilt_deg(batch["quaternion"]))
    loss, q, label, tilt = (torch.cat(rows[k]).cpu() for k in ("loss", "q", "label", "tilt"))
    pos, pred, high = label > 0.5, q > 0.5, q > 0.9
    tilted = pos & (tilt > 40)
    return {"checkpoint": path, "grasps": len(label), "loss": float(loss.mean()),
            "accuracy": float((pred == pos).float().mean()),
            "precision": float((pred & pos).sum() / max(int(pred.sum()), 1)),
            "recall": float((pred & pos).sum() / max(int(pos.sum()), 1)),
            "share_above_0.9": float(high.float().mean()),
            "precision_above_0.9": float((high & pos).sum() / max(int(high.sum()), 1)),
            "tilted_positives": int(tilted.sum()),
            "tilted_recall": float((pred & tilted).sum() / max(int(tilted.sum()), 1)),
            "tilted_mean_quality": float(q[tilted].mean()) if tilted.any() else None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--data", nargs="+", required=True, help="held-out dataset folders")
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()
    device = resolve_device(args.device)
    data = GraspDataset(load_shards(args.data), "all", 0.0, True, None, 0)
    print(f"held-out: {data.report}")
    for path in args.checkpoints:
        print(json.dumps(evaluate(path, data, device)), flush=True)


if __name__ == "__main__":
    main()
