"""Train VGN on grasp shards: VGN's loss, per-scene batching, logs, curves and checkpoints.

Validation data are separate dataset directories generated on held-out objects
(``SET@heldout``), so the validation split is by object. Every epoch refreshes the best
checkpoint (lowest validation loss), the curves and a training state (``<out>.state.pt``:
weights, optimiser, RNG, history) from which ``resume=True`` continues after an interruption.

Each step runs the network once per scene of the batch and evaluates the heads only at that
scene's labelled grasps (through :class:`FoldedVGN`, an exact rewrite of the network), which
is far cheaper than one forward pass per grasp or dense heads. Batches, with their
augmentation, are built on the training device from a copy of the whole dataset there
(:meth:`GraspDataset.batches`), so no loader processes are needed.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from nbv_mj.configs import check_literals
from nbv_mj.errors import ConfigError, InputError
from nbv_mj.grasping.checkpoint import read_checkpoint, save_checkpoint
from nbv_mj.grasping.conventions import conventions_for
from nbv_mj.grasping.postprocess import smooth_quality
from nbv_mj.grasping.score_prior import refuse_shifted
from nbv_mj.grasping.network import (
    FoldedVGN,
    InputMapping,
    VGNNet,
    check_input_mapping,
    resolve_device,
)
from nbv_mj.training.dataset import AugmentConfig, GraspDataset, check_same_physics, load_shards


@dataclass
class TrainConfig:
    """Training parameters (VGN's optimiser and loss weights).

    Attributes:
        epochs: Passes over the (balanced) training scenes.
        batch_size: Scenes per step; every grasp of each scene is used.
        lr: Adam learning rate (paper: 3e-4).
        lr_schedule: ``"cosine"``: decay to 0 over the run, whose length is ``epochs`` or, when
            sooner, ``time_limit_s`` (progress = the larger fraction); or ``"constant"`` (VGN).
        augment: Random rotation about z and xy translation of each training scene.
        augment_config: The augmentation's parameters when ``augment`` is on.
        balance: Downsample the majority label in each split.
        input_mapping: The network input (:func:`~nbv_mj.grasping.network.tsdf_to_network_input`).
        width_weight: Weight of the width MSE (voxel units) in the loss (VGN: 0.01).
        quality_sigma: Gaussian smoothing (voxels) applied to the dense quality before the BCE;
            0 trains the raw per-voxel quality as VGN does. Detection thresholds the quality
            after VGN's sigma = 1 smoothing, so training that same smoothed field keeps it
            calibrated there; a network trained per voxel is spiky and its smoothed peaks fall
            under 0.9 (docs/model/model_card_v2.md at commit fbefc57).
        device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
        seed: Seeds the split, balancing, initialisation, shuffling and augmentation.
        time_limit_s: Stop after the epoch during which this much wall time has passed.
        init_checkpoint: Start from this checkpoint's weights (fine-tuning) instead of a random
            initialisation; None = random.
    """

    epochs: int = 30
    batch_size: int = 16
    lr: float = 3e-4
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    augment: bool = True
    augment_config: AugmentConfig = field(default_factory=AugmentConfig)
    balance: bool = True
    input_mapping: InputMapping = "observed"
    width_weight: float = 0.01
    quality_sigma: float = 1.0
    device: str = "auto"
    seed: int = 0
    time_limit_s: float | None = None
    init_checkpoint: str | None = None

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ConfigError(f"TrainConfig.{name} must be an int >= 1, got {getattr(self, name)!r}")
        if not self.lr > 0:
            raise ConfigError(f"TrainConfig.lr must be > 0, got {self.lr}")
        check_input_mapping(self.input_mapping)
        check_literals(self)
        if not self.quality_sigma >= 0:
            raise ConfigError(f"TrainConfig.quality_sigma must be >= 0 voxels, got {self.quality_sigma}")
        if self.init_checkpoint is not None and not Path(self.init_checkpoint).is_file():
            raise ConfigError(f"TrainConfig.init_checkpoint {self.init_checkpoint} is not a file; pass "
                              "an existing .pt checkpoint (e.g. assets/weights/vgn.pt) or none")


@dataclass
class TrainResult:
    """What :func:`train` produced: the checkpoint, per-epoch history and the data counts."""

    checkpoint: Path
    curves_json: Path
    curves_png: Path
    history: list[dict]
    counts: dict


def symmetric_quaternion(q: Tensor) -> Tensor:
    """xyzw quaternion of ``R @ R_z(pi)``: the same parallel-jaw grasp with the fingers swapped."""
    x, y, z, w = q.unbind(-1)
    return torch.stack([y, -x, w, -z], dim=-1)


def vgn_loss(raw: Tensor, label: Tensor, quaternion: Tensor, width: Tensor,
             width_weight: float = 0.01) -> tuple[Tensor, Tensor]:
    """VGN's loss at N grasps; returns ``(mean loss, per-grasp loss)``.

    ``raw`` are the ``(N, 6)`` raw head outputs (quality logit, quaternion, width in voxels).
    BCE on quality for all grasps; for positives only, ``1 - |<q_pred, q>|`` minimised over
    the two symmetric targets, plus ``width_weight`` times the squared width error.
    """
    q_pred = F.normalize(raw[:, 1:5], dim=1)
    bce = F.binary_cross_entropy_with_logits(raw[:, 0], label, reduction="none")
    rot = torch.minimum(1 - (q_pred * quaternion).sum(1).abs(),
                        1 - (q_pred * symmetric_quaternion(quaternion)).sum(1).abs())
    per_grasp = bce + label * (rot + width_weight * (raw[:, 5] - width) ** 2)
    return per_grasp.mean(), per_grasp


class _EpochStats:
    """Accumulates the loss and the confusion counts (quality > 0.5 predicts success)."""

    def __init__(self) -> None:
        self.loss = 0.0
        self.n = self.tp = self.fp = self.fn = self.tn = 0

    def add(self, per_grasp: Tensor, logit: Tensor, label: Tensor) -> None:
        pred, pos = logit > 0, label > 0.5
        self.loss += float(per_grasp.sum())
        self.n += len(label)
        self.tp += int((pred & pos).sum())
        self.fp += int((pred & ~pos).sum())
        self.fn += int((~pred & pos).sum())
        self.tn += int((~pred & ~pos).sum())

    def summary(self, prefix: str) -> dict:
        n = max(self.n, 1)
        return {f"{prefix}_loss": self.loss / n, f"{prefix}_accuracy": (self.tp + self.tn) / n,
                f"{prefix}_precision": self.tp / max(self.tp + self.fp, 1),
                f"{prefix}_recall": self.tp / max(self.tp + self.fn, 1), f"{prefix}_grasps": self.n}


def head_outputs(fast: FoldedVGN, batch: dict[str, Tensor], quality_sigma: float) -> Tensor:
    """Raw ``(N, 6)`` head outputs at the batch's grasps; with ``quality_sigma`` > 0 the quality
    column is the logit of the Gaussian-smoothed dense quality there, as detection sees it."""
    coarse = fast.coarse_features(batch["input"])
    if quality_sigma == 0:
        return fast.heads_at(coarse, batch["index"])
    quality = smooth_quality(torch.sigmoid(fast.dense(coarse, ("quality",))[:, 0]), quality_sigma)
    b, i, j, k = batch["index"].unbind(1)
    logit = torch.logit(quality[b, i, j, k], eps=1e-6)
    return torch.cat([logit[:, None], fast.heads_at(coarse, batch["index"], ("rotation", "width"))], dim=1)


def initial_network(config: TrainConfig, device: torch.device) -> VGNNet:
    """The network training starts from: ``config.init_checkpoint``'s weights, or a fresh
    initialisation (seeded by the caller's ``torch.manual_seed``)."""
    net = VGNNet(config.input_mapping).to(device)
    if config.init_checkpoint is not None:
        # The weights may come from a network of the other input mapping: fine-tuning adapts them.
        init, metadata, conventions = read_checkpoint(config.init_checkpoint, device=device)
        refuse_shifted(conventions, metadata, config.init_checkpoint)
        if conventions != conventions_for(init.input_mapping):  # e.g. imported with import-vgn
            warnings.warn(f"--init {config.init_checkpoint} reads its outputs by other conventions than ours "
                          f"({conventions}); the network is fine-tuned on our labels and saved with ours",
                          stacklevel=2)
        net.load_state_dict(init.state_dict())
    return net


def _run_epoch(net: VGNNet, batches: Iterable[dict[str, Tensor]], config: TrainConfig,
               optimiser: torch.optim.Optimizer | None) -> _EpochStats:
    stats = _EpochStats()
    net.train(optimiser is not None)
    with torch.set_grad_enabled(optimiser is not None):
        for b in batches:
            if not len(b["label"]):
                continue  # augmentation moved every grasp of these scenes out of the grid
            raw = head_outputs(FoldedVGN(net), b, config.quality_sigma)
            loss, per_grasp = vgn_loss(raw, b["label"], b["quaternion"], b["width"], config.width_weight)
            if optimiser is not None:
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
            stats.add(per_grasp.detach(), raw[:, 0].detach(), b["label"])
    return stats


def scheduled_lr(config: TrainConfig, epoch: int, elapsed_s: float) -> float:
    """Learning rate for ``epoch`` (1-based), started ``elapsed_s`` seconds into the run."""
    if config.lr_schedule == "constant":
        return config.lr
    progress = (epoch - 1) / config.epochs
    if config.time_limit_s:
        progress = max(progress, elapsed_s / config.time_limit_s)
    return 0.5 * config.lr * (1.0 + math.cos(math.pi * min(progress, 1.0)))


def save_curves(history: list[dict], json_path: Path, png_path: Path) -> None:
    """Write the per-epoch history as JSON and plot loss and validation metrics to a PNG."""
    json_path.write_text(json.dumps(history, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [h["epoch"] for h in history]
    fig, (ax_l, ax_m) = plt.subplots(1, 2, figsize=(10, 4))
    for split in ("train", "val"):
        if f"{split}_loss" in history[0]:
            ax_l.plot(epochs, [h[f"{split}_loss"] for h in history], label=split)
            for m, style in (("accuracy", "-"), ("precision", "--"), ("recall", ":")):
                ax_m.plot(epochs, [h[f"{split}_{m}"] for h in history], style,
                          color="C0" if split == "train" else "C1", label=f"{split} {m}")
    ax_l.set(xlabel="epoch", ylabel="loss", title="VGN loss")
    ax_m.set(xlabel="epoch", ylabel="fraction", title="quality > 0.5 vs label", ylim=(0, 1))
    ax_l.legend()
    ax_m.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)


def _config_record(config: TrainConfig) -> dict:
    return {k: (asdict(v) if k == "augment_config" else v) for k, v in vars(config).items()}


def state_path(out: Path) -> Path:
    """Where :func:`train` keeps the state that a resumed run continues from."""
    return out.with_suffix(".state.pt")


def _load_state(out: Path, config: TrainConfig, data: list[str], val_data: list[str]) -> dict:
    path = state_path(out)
    if not path.is_file():
        raise InputError(f"cannot resume: {path} does not exist; start without --resume")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a damaged file
        raise InputError(f"cannot resume: {path} is unreadable ({type(exc).__name__}); delete it and "
                         "start again") from exc
    stored = {**state["config"], "epochs": None, "time_limit_s": None}
    given = {**json.loads(json.dumps(_config_record(config))), "epochs": None, "time_limit_s": None}
    diff = sorted(k for k in set(stored) | set(given) if stored.get(k) != given.get(k))
    if diff or state["data"] != data or state["val_data"] != val_data:
        what = diff + (["data"] if state["data"] != data else []) + \
            (["val_data"] if state["val_data"] != val_data else [])
        raise InputError(f"cannot resume {path}: it was trained with other {', '.join(what)}; pass the "
                         "same data and settings (only --epochs and --time-limit may change)")
    return state


def train(data: Sequence[str | os.PathLike], out: str | os.PathLike, config: TrainConfig | None = None,
          val_data: Sequence[str | os.PathLike] = (), resume: bool = False,
          log: Callable[[str], None] = print) -> TrainResult:
    """Train VGN on the shards in ``data``, validate on ``val_data``, write the checkpoint to ``out``.

    Writes ``out`` (the epoch with the lowest validation loss; the last epoch without
    validation data), ``<out>.curves.json``, ``<out>.curves.png`` and ``<out>.state.pt``, all
    refreshed after each epoch. ``resume`` continues from the state file (same data and
    settings; ``epochs`` and ``time_limit_s`` may grow). Backs ``nbv-mj train``.
    """
    config = config or TrainConfig()
    out = Path(out)
    if out.suffix != ".pt":
        raise InputError(f"--out {out} must be a .pt checkpoint path")
    device = resolve_device(config.device)
    data_dirs = [str(Path(d).resolve()) for d in data]
    val_dirs = [str(Path(d).resolve()) for d in val_data]
    overlap = sorted(set(data_dirs) & set(val_dirs))
    if overlap:
        raise InputError(f"{overlap[0]} is both training and validation data; validate on data of "
                         "held-out objects (`nbv-mj datagen --objects SET@heldout`)")
    check_same_physics([*data_dirs, *val_dirs])
    state = _load_state(out, config, data_dirs, val_dirs) if resume else None
    torch.manual_seed(config.seed)
    augment = config.augment_config if config.augment else None
    train_set = GraspDataset(load_shards(data, config.input_mapping), config.balance, augment, config.seed)
    val_set = GraspDataset(load_shards(val_data, config.input_mapping), config.balance, None, config.seed) \
        if val_dirs else None
    if not len(train_set):
        raise InputError(f"no training grasps in {list(map(str, data))} after balancing; generate more data")
    counts = {"train": asdict(train_set.report), **({"val": asdict(val_set.report)} if val_set else {})}
    log(f"train: {train_set.report}")
    if val_set:
        log(f"val:   {val_set.report}")

    has_val = val_set is not None and len(val_set) > 0
    generator = torch.Generator().manual_seed(config.seed)  # batch order and augmentation
    net = initial_network(config, device)
    optimiser = torch.optim.Adam(net.parameters(), lr=config.lr)
    curves_json, curves_png = out.with_suffix(".curves.json"), out.with_suffix(".curves.png")
    history: list[dict] = []
    best, elapsed_before = math.inf, 0.0
    if state is not None:
        net.load_state_dict(state["net"])
        optimiser.load_state_dict(state["optimiser"])
        generator.set_state(state["generator"])
        history, best, elapsed_before = json.loads(state["history"]), state["best"], state["elapsed_s"]
        log(f"resumed {state_path(out)} after epoch {len(history)}")
    start = time.perf_counter() - elapsed_before
    for epoch in range(len(history) + 1, config.epochs + 1):
        t0 = time.perf_counter()
        lr = scheduled_lr(config, epoch, t0 - start)
        for group in optimiser.param_groups:
            group["lr"] = lr
        stats = _run_epoch(net, train_set.batches(config.batch_size, device, True, generator),
                           config, optimiser)
        row = {"epoch": epoch, "lr": lr, **stats.summary("train")}
        if has_val:
            val = _run_epoch(net, val_set.batches(config.batch_size, device, False), config, None)
            row.update(val.summary("val"))
        row["epoch_s"] = time.perf_counter() - t0
        history.append(row)
        score = row["val_loss"] if has_val else -epoch  # no validation data: keep the last epoch
        log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
        if score < best:
            best = score
            save_checkpoint(out, net, {
                "epoch": epoch, "metrics": row, "counts": counts, "config": _config_record(config),
                "data": data_dirs, "val_data": val_dirs, "device": str(device),
                "device_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
                "torch": torch.__version__, "wall_s": time.perf_counter() - start,
            })
        save_curves(history, curves_json, curves_png)
        _save_state(out, net, optimiser, generator, history, best, time.perf_counter() - start,
                    config, data_dirs, val_dirs)
        if config.time_limit_s is not None and time.perf_counter() - start > config.time_limit_s:
            log(f"time limit {config.time_limit_s} s reached after epoch {epoch}")
            break
    return TrainResult(out, curves_json, curves_png, history, counts)


def _save_state(out: Path, net: VGNNet, optimiser: torch.optim.Optimizer, generator: torch.Generator,
                history: list[dict], best: float, elapsed_s: float, config: TrainConfig,
                data: list[str], val_data: list[str]) -> None:
    path = state_path(out)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"net": net.state_dict(), "optimiser": optimiser.state_dict(),
                "generator": generator.get_state(), "history": json.dumps(history), "best": best,
                "elapsed_s": elapsed_s, "config": json.loads(json.dumps(_config_record(config))),
                "data": data, "val_data": val_data}, tmp)
    os.replace(tmp, path)
