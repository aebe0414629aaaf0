"""How confident and how right a VGN checkpoint is at the labelled grasps of the validation split.

Prints, for the raw per-voxel quality and for the quality after detection's sigma = 1 Gaussian
smoothing: the share of validation grasps scoring above 0.9 and their precision, and the
accuracy at 0.5. The split is the one training holds out with TrainConfig's defaults (seed 0,
10 % of scenes), so pass the dataset folders in the order training read them.

    .venv/bin/python scripts/vgn_calibration.py assets/weights/vgn.pt \
        runs/datagen/local_packed_train_s100 runs/data/packed runs/data/pile
"""

from __future__ import annotations

import argparse

import torch

from nbv_mj.grasping.checkpoint import load_checkpoint
from nbv_mj.grasping.dataset import GraspDataset, load_shards
from nbv_mj.grasping.network import FoldedVGN
from nbv_mj.grasping.train import TrainConfig, head_outputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint")
    parser.add_argument("data", nargs="+", help="dataset folders, in the order training read them")
    args = parser.parse_args()
    torch.set_num_threads(1)
    net, _ = load_checkpoint(args.checkpoint)
    defaults = TrainConfig()
    val = GraspDataset(load_shards(args.data), "val", defaults.val_fraction, True, None, defaults.seed)
    fast = FoldedVGN(net.eval())
    quality: dict[float, list[torch.Tensor]] = {0.0: [], 1.0: []}
    labels = []
    with torch.inference_mode():
        for batch in val.batches(8, torch.device("cpu"), False):
            for sigma, rows in quality.items():
                rows.append(torch.sigmoid(head_outputs(fast, batch, sigma)[:, 0]))
            labels.append(batch["label"])
    positive = torch.cat(labels).numpy() > 0.5
    for sigma, rows in quality.items():
        q = torch.cat(rows).numpy()
        high = q > 0.9
        print(f"sigma={sigma}: {high.mean() * 100:.1f} % of {len(q)} val grasps score > 0.9, "
              f"precision {positive[high].mean() * 100:.1f} %; "
              f"accuracy@0.5 {((q > 0.5) == positive).mean() * 100:.1f} %")


if __name__ == "__main__":
    main()
