"""How well VGN's quality predicts success: a reliability table and plot on labelled grasps.

The quality that matters is the one detection thresholds: the dense quality after the σ = 1
Gaussian smoothing, read at each labelled grasp's voxel. On data of objects the network never
saw (``SET@heldout``) and with the labels' natural balance, a calibrated network's grasps
scored ≥ 0.9 succeed at least 90 % of the time; the bins show where it is over- or
under-confident. Backs ``nbv-mj calibrate``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping.checkpoint import read_checkpoint
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.grasping.network import FoldedVGN
from nbv_mj.training.dataset import GraspDataset, load_shards
from nbv_mj.training.train import head_outputs

THRESHOLDS = (0.5, 0.7, 0.8, 0.9)


def predicted_quality(checkpoint: str | os.PathLike, data: Sequence[str | os.PathLike],
                      device: str = "cpu", batch_size: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """``(quality, label)`` of every labelled grasp in ``data``: the smoothed quality at the voxel
    that scores it under the checkpoint's conventions (ours: the TCP's; VGN's: the finger base's)."""
    net, _, conventions = read_checkpoint(checkpoint, device)
    dataset = GraspDataset(load_shards(data, net.input_mapping, conventions), balance=False)
    fast = FoldedVGN(net)
    qualities, labels = [], []
    with torch.inference_mode():
        for batch in dataset.batches(batch_size, device, shuffle=False):
            raw = head_outputs(fast, batch, DetectionConfig().sigma)
            # raw[:, 0] is the smoothed quality's logit, where a shifted prior applies (score_prior)
            qualities.append(torch.sigmoid(raw[:, 0] + conventions.quality_logit_offset).cpu().numpy())
            labels.append(batch["label"].cpu().numpy())
    return np.concatenate(qualities), np.concatenate(labels)


def reliability_table(quality: np.ndarray, label: np.ndarray, bins: int = 10) -> dict:
    """Binned predicted vs measured success, and precision and share above each threshold."""
    if not len(quality):
        raise InputError("no labelled grasps to calibrate on; pass dataset folders with grasps")
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(quality, edges) - 1, 0, bins - 1)
    rows = []
    for b in range(bins):
        inside = which == b
        n = int(inside.sum())
        rows.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "count": n,
                     "predicted": float(quality[inside].mean()) if n else None,
                     "success_rate": float(label[inside].mean()) if n else None})
    above = {}
    positives, negatives = max(int(label.sum()), 1), max(int((label == 0).sum()), 1)
    for t in THRESHOLDS:
        chosen = quality >= t
        n = int(chosen.sum())
        tp, fp = int(label[chosen].sum()), int(n - label[chosen].sum())
        # As if positives and negatives were equally many, as in training's balanced batches.
        balanced = tp / positives / (tp / positives + fp / negatives) if n else None
        above[f"{t:g}"] = {"count": n, "share": n / len(quality),
                           "precision": tp / n if n else None, "precision_balanced": balanced}
    accuracy = float(((quality > 0.5) == (label > 0.5)).mean())
    return {"grasps": len(quality), "positives": int(label.sum()), "base_rate": float(label.mean()),
            "accuracy_at_0.5": accuracy, "bins": rows, "above": above}


def plot_reliability(table: dict, path: Path, title: str) -> None:
    """Predicted against measured success per bin, with the bins' grasp counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in table["bins"] if r["count"]]
    fig, (ax, ax_n) = plt.subplots(2, 1, figsize=(5, 6), sharex=True, height_ratios=(3, 1))
    ax.plot([0, 1], [0, 1], "k:", label="calibrated")
    ax.plot([r["predicted"] for r in rows], [r["success_rate"] for r in rows], "o-", label="measured")
    p90 = table["above"]["0.9"]["precision"]
    ax.axvline(0.9, color="C3", lw=0.8)
    ax.set(ylabel="measured success rate", xlim=(0, 1), ylim=(0, 1),
           title=f"{title}\nprecision at >= 0.9: {'-' if p90 is None else f'{100 * p90:.1f} %'}")
    ax.legend(loc="upper left")
    ax_n.bar([(r["lo"] + r["hi"]) / 2 for r in rows], [r["count"] for r in rows], width=0.09)
    ax_n.set(xlabel="predicted quality (smoothed, as detection thresholds it)", ylabel="grasps")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def calibrate(checkpoint: str | os.PathLike, data: Sequence[str | os.PathLike], out: str | os.PathLike,
              device: str = "cpu") -> dict:
    """Write ``reliability.json`` and ``reliability.png`` for a checkpoint on ``data`` into ``out``."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create --out {out} ({exc.strerror}); pass a writable folder") from exc
    quality, label = predicted_quality(checkpoint, data, device)
    table = {"checkpoint": str(checkpoint), "data": [str(d) for d in data],
             **reliability_table(quality, label)}
    (out / "reliability.json").write_text(json.dumps(table, indent=1))
    plot_reliability(table, out / "reliability.png", Path(str(checkpoint)).name)
    return table


def summary_line(table: dict, out: str | os.PathLike) -> str:
    """One line on a :func:`calibrate` table: the base rate, and the share and precision of the
    grasps scored >= 0.9 (``nbv-mj calibrate``)."""
    at = table["above"]["0.9"]
    precision = "-" if at["precision"] is None else \
        f"{100 * at['precision']:.1f} % ({100 * at['precision_balanced']:.1f} % balanced)"
    return (f"{table['grasps']} grasps ({100 * table['base_rate']:.1f} % succeed); scored >= 0.9: "
            f"{100 * at['share']:.1f} %, precision {precision}; {out}/reliability.png")
