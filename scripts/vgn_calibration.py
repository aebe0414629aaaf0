"""How confident and how right a VGN checkpoint is at the labelled grasps of the validation split.

Prints, for the raw per-voxel quality and for the quality after detection's sigma = 1 Gaussian
smoothing: the share of validation grasps scoring above 0.9 and their precision, and the
accuracy at 0.5. The split is the one training holds out (same seed and fraction).

    .venv/bin/python scripts/vgn_calibration.py assets/weights/vgn.pt runs/data/packed runs/data/pile ...
"""
import sys

import torch
from nbv_mj.grasping.checkpoint import load_checkpoint
from nbv_mj.grasping.dataset import GraspDataset, load_shards
from nbv_mj.grasping.network import FoldedVGN
from nbv_mj.grasping.train import head_outputs
torch.set_num_threads(1)
net, meta = load_checkpoint(sys.argv[1])
shards = load_shards(sys.argv[2:])
val = GraspDataset(shards, "val", 0.1, True, None, 0)
fast = FoldedVGN(net.eval())
out = {0.0: [], 1.0: []}; labels = []
with torch.inference_mode():
    for b in val.batches(8, torch.device("cpu"), False):
        for s in out:
            out[s].append(torch.sigmoid(head_outputs(fast, b, s)[:, 0]))
        labels.append(b["label"])
y = torch.cat(labels).numpy() > 0.5
for s, v in out.items():
    q = torch.cat(v).numpy()
    hi = q > 0.9
    print(f"sigma={s}: {hi.mean()*100:.1f} % of {len(q)} val grasps score > 0.9, precision {y[hi].mean()*100:.1f} %; "
          f"accuracy@0.5 {((q > .5) == y).mean()*100:.1f} %")
