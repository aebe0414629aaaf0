"""Scratch (session 28, not part of the package): precision at 0.9 of the shipped weights with and
without test-time averaging of the quality over the four 90-degree turns of the grid about its
vertical axis (k), and over the half turn alone. Output: output.txt beside it, from

  .venv/bin/python docs/results/calibration_tta/tta_calib.py assets/weights/vgn.pt \
      DATA/vgn_packed_heldout DATA/vgn_pile_heldout

where DATA holds the held-out folders of `scripts/datagen_vgn.sh` (seed 0; here regenerated with
`nbv-mj datagen --scene K --objects vgn:K/train@heldout --grasps 24000 --workers 2 --seed 0`)."""
import sys
import numpy as np, torch
from nbv_mj.grasping.checkpoint import read_checkpoint
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.grasping.network import FoldedVGN
from nbv_mj.grasping.postprocess import smooth_quality
from nbv_mj.training.dataset import GraspDataset, load_shards
from nbv_mj.training.reliability import reliability_table
torch.set_num_threads(2)
ckpt = sys.argv[1]; data = sys.argv[2:]
net, _, conv = read_checkpoint(ckpt, "cpu")
ds = GraspDataset(load_shards(data, net.input_mapping, conv), balance=False)
fast = FoldedVGN(net)
sigma = DetectionConfig().sigma
out = {n: [] for n in ("plain", "tta4", "tta2")}
labels = []
with torch.inference_mode():
    for batch in ds.batches(16, "cpu", shuffle=False):
        x = batch["input"]
        qs = []
        for r in range(4):
            q = torch.sigmoid(fast.dense(fast.coarse_features(torch.rot90(x, r, dims=(2, 3))), ("quality",))[:, 0])
            qs.append(torch.rot90(q, -r, dims=(1, 2)))
        b, i, j, k = batch["index"].unbind(1)
        for name, q in (("plain", qs[0]), ("tta4", torch.stack(qs).mean(0)), ("tta2", (qs[0] + qs[2]) / 2)):
            s = smooth_quality(q, sigma)
            logit = torch.logit(s[b, i, j, k], eps=1e-6)
            out[name].append(torch.sigmoid(logit + conv.quality_logit_offset).numpy())
        labels.append(batch["label"].numpy())
label = np.concatenate(labels)
for name, v in out.items():
    t = reliability_table(np.concatenate(v), label)
    print(name, t["grasps"], round(t["base_rate"], 4), {k: (a["count"], round(a["precision"] or 0, 4)) for k, a in t["above"].items()})
