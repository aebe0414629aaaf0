"""A checkpoint's quality referred to another share of positive labels (``nbv-mj shift-prior``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import InputError
from nbv_mj.grasping.checkpoint import read_checkpoint, save_checkpoint
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.graphed import dense_detection
from nbv_mj.grasping.postprocess import DetectionConfig
from nbv_mj.grasping.score_prior import shift_score_prior
from nbv_mj.training.dataset import ShardWriter
from nbv_mj.training.reliability import predicted_quality
from nbv_mj.training.train import TrainConfig, initial_network

T_BASE_TASK = np.eye(4)
COUNTS = {"train": {"positives_before": 300, "negatives_before": 700, "positives": 300, "negatives": 300}}
OFFSET = math.log(0.3 / 0.7) - math.log(0.2 / 0.8)  # a 30 % training share referred to 20 %


def logit(q: torch.Tensor) -> torch.Tensor:
    return torch.logit(q.double(), eps=1e-6)


@pytest.fixture(scope="module")
def trained(untrained_net, tmp_path_factory):
    """An (untrained) checkpoint that records training counts, and its copy shifted to 20 %."""
    folder = tmp_path_factory.mktemp("prior")
    source = save_checkpoint(folder / "net.pt", untrained_net, {"counts": COUNTS})
    shifted, offset = shift_score_prior(source, folder / "shifted.pt", reference_share=0.2)
    return source, shifted, offset


def test_the_offset_is_the_difference_of_the_two_priors_logits(trained):
    source, shifted, offset = trained
    assert offset == pytest.approx(OFFSET)
    before, after = read_checkpoint(source), read_checkpoint(shifted)
    assert after.conventions.quality_logit_offset == pytest.approx(OFFSET)
    assert before.conventions.quality_logit_offset == 0.0
    for name, value in before.net.state_dict().items():  # the weights are untouched
        assert torch.equal(after.net.state_dict()[name], value), name
    assert after.metadata["score_prior"]["shifted_from"] == str(source)


def test_detection_shifts_the_smoothed_quality_exactly(trained, grid_with_block):
    source, shifted, _ = trained
    values, weights = grid_with_block((14, 14, 0), (26, 26, 12))
    plain = VGN(source).detect_with_quality(values, weights, T_BASE_TASK, 0.0075)
    moved = VGN(shifted).detect_with_quality(values, weights, T_BASE_TASK, 0.0075)
    q, q_moved = plain.quality.smoothed_torch, moved.quality.smoothed_torch
    inside = (q > 1e-5) & (q < 1 - 1e-5)
    assert inside.sum() > 1000
    torch.testing.assert_close(logit(q_moved)[inside] - logit(q)[inside],
                               torch.full_like(logit(q)[inside], OFFSET), atol=1e-4, rtol=0)
    # The CUDA graph captures dense_detection; on the CPU it must give the same shifted grid.
    vgn = VGN(shifted)
    with torch.inference_mode():
        dense = dense_detection(vgn.folded, torch.as_tensor(values), torch.as_tensor(weights), vgn.conventions,
                                DetectionConfig(), 0.0075)
    torch.testing.assert_close(dense.smoothed, q_moved, atol=1e-5, rtol=0)


def test_calibration_reads_the_shifted_quality(trained, tmp_path):
    source, shifted, _ = trained
    rng = np.random.default_rng(0)
    with ShardWriter(tmp_path / "data", {"voxel_size": 0.0075}) as writer:
        values = rng.uniform(-1, 1, (40, 40, 40)).astype(np.float32)
        writer.add_scene(0, values, np.ones_like(values), rng.uniform(0.05, 0.25, (8, 3)),
                         np.tile([0.0, 0.0, 0.0, 1.0], (8, 1)), np.full(8, 0.04), np.arange(8) % 2)
    plain, labels = predicted_quality(source, [tmp_path / "data"])
    moved, _ = predicted_quality(shifted, [tmp_path / "data"])
    assert len(plain) == 8 and labels.sum() == 4
    np.testing.assert_allclose(logit(torch.as_tensor(moved)) - logit(torch.as_tensor(plain)), OFFSET, atol=1e-4)


def test_bad_shifts_are_refused_by_name(trained, untrained_net, tmp_path):
    source, shifted, _ = trained
    with pytest.raises(InputError, match="already shifted"):
        shift_score_prior(shifted, tmp_path / "twice.pt")
    with pytest.raises(InputError, match="strictly between 0 and 1"):
        shift_score_prior(source, tmp_path / "x.pt", reference_share=1.0)
    with pytest.raises(InputError, match="is the input checkpoint"):
        shift_score_prior(source, source)
    bare = save_checkpoint(tmp_path / "bare.pt", untrained_net)
    with pytest.raises(InputError, match="records no training counts"):
        shift_score_prior(bare, tmp_path / "x.pt")
    assert not (tmp_path / "x.pt").exists()
    res = CliRunner().invoke(app, ["shift-prior", "--checkpoint", str(shifted), "--out", str(tmp_path / "y.pt")])
    assert res.exit_code == 2 and "already shifted" in res.output and len(res.output.strip().splitlines()) == 1
    res = CliRunner().invoke(app, ["shift-prior", "--checkpoint", str(source), "--out", str(tmp_path / "z.pt")])
    assert res.exit_code == 0 and "quality logit +" in res.output  # 30 % referred to v3's 26.5 %


def test_fine_tuning_from_a_shifted_checkpoint_is_refused(trained):
    source, shifted, _ = trained
    with pytest.raises(InputError, match=f"fine-tune from {source}"):
        initial_network(TrainConfig(init_checkpoint=str(shifted)), torch.device("cpu"))
