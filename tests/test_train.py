"""VGN loss and a short CPU training run on small geometric box scenes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from nbv_mj.errors import ConfigError, InputError
from nbv_mj.grasping.checkpoint import load_checkpoint
from nbv_mj.training.dataset import ShardWriter
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.postprocess import smooth_quality
from nbv_mj.grasping.network import FoldedVGN, VGNNet
from nbv_mj.training.train import (
    TrainConfig,
    head_outputs,
    initial_network,
    scheduled_lr,
    symmetric_quaternion,
    train,
    vgn_loss,
)

G = 40
VS = 0.0075
TRUNC = 4 * VS
CENTRES = (np.indices((G, G, G)).transpose(1, 2, 3, 0) + 0.5) * VS


def box_scene(rng: np.random.Generator, n_grasps: int = 48):
    """One box on the table; top-down grasps labelled by a geometric rule.

    A grasp succeeds when its TCP is over the box top and the box is narrower than 7 cm along
    the closing axis; grasps beside the box or across its wide side fail.
    """
    size = np.r_[rng.uniform(0.03, 0.11, 2), rng.uniform(0.03, 0.08)]
    centre = np.r_[rng.uniform(0.09, 0.21, 2), size[2] / 2]
    lo, hi = centre - size / 2, centre + size / 2
    outside = np.linalg.norm(np.maximum(np.maximum(lo - CENTRES, CENTRES - hi), 0), axis=-1)
    inside = np.minimum(np.min(CENTRES - lo, axis=-1), np.min(hi - CENTRES, axis=-1))
    sd = np.where(inside > 0, -inside, outside)
    weights = (sd >= -TRUNC).astype(np.float32)
    values = np.where(weights > 0, np.clip(sd / TRUNC, -1, 1), 0).astype(np.float32)

    on_top = np.arange(n_grasps) % 2 == 0
    xy = np.where(on_top[:, None], rng.uniform(lo[:2] + 0.005, hi[:2] - 0.005, (n_grasps, 2)),
                  rng.uniform(0.01, 0.29, (n_grasps, 2)))
    over_box = ((xy > lo[:2]) & (xy < hi[:2])).all(axis=1)
    z = np.where(over_box, hi[2] - 0.01, rng.uniform(0.01, 0.05, n_grasps))
    yaw_90 = rng.random(n_grasps) < 0.5
    yaw = np.where(yaw_90, 90.0, 0.0) + rng.uniform(-10, 10, n_grasps)
    quat = Rotation.from_euler("ZX", np.c_[yaw, np.full(n_grasps, 180.0)], degrees=True).as_quat()
    across = np.where(yaw_90, size[1], size[0])  # box extent along the closing axis
    label = (over_box & (across < 0.07)).astype(np.uint8)
    width = np.where(label, across, 0.0)
    return values, weights, np.c_[xy, z], quat, width, label


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: on a shared 2-core machine OpenMP spinning makes 2 threads ~4x slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _box_dataset(out, seed: int, scenes: int):
    rng = np.random.default_rng(seed)
    with ShardWriter(out, {"voxel_size": VS, "generator": "test boxes"}, scenes_per_shard=4) as w:
        for i in range(scenes):
            w.add_scene(i, *box_scene(rng))
    return out


@pytest.fixture(scope="module")
def box_data(tmp_path_factory):
    return _box_dataset(tmp_path_factory.mktemp("boxes"), seed=0, scenes=4)


@pytest.fixture(scope="module")
def box_val_data(tmp_path_factory):
    return _box_dataset(tmp_path_factory.mktemp("val_boxes"), seed=1, scenes=2)


def test_symmetric_quaternion_is_half_turn_about_approach():
    q = Rotation.random(20, random_state=0)
    expect = (q * Rotation.from_euler("z", np.pi)).as_matrix()
    got = Rotation.from_quat(symmetric_quaternion(torch.from_numpy(q.as_quat())).numpy()).as_matrix()
    np.testing.assert_allclose(got, expect, atol=1e-9)


def test_vgn_loss_terms():
    q = torch.from_numpy(Rotation.random(4, random_state=1).as_quat()).float()
    label = torch.tensor([1.0, 1.0, 0.0, 0.0])
    width = torch.tensor([4.0, 5.0, 6.0, 7.0])
    logit = torch.tensor([2.0, -1.0, 0.5, -3.0])
    # Predict the targets (or their symmetric twin, with either sign) exactly: only BCE remains.
    q_pred = torch.stack([q[0], -symmetric_quaternion(q[1]), q[2], q[3]])
    raw = torch.cat([logit[:, None], q_pred * 3.0, width[:, None]], dim=1)
    loss, per = vgn_loss(raw, label, q, width)
    bce = torch.nn.functional.binary_cross_entropy(torch.sigmoid(logit), label, reduction="none")
    torch.testing.assert_close(per, bce, atol=1e-6, rtol=1e-5)
    # Rotation and width errors count for positives only, width scaled by 0.01.
    raw_bad = raw.clone()
    raw_bad[:, 5] += 10.0
    _, per_bad = vgn_loss(raw_bad, label, q, width)
    torch.testing.assert_close(per_bad - per, torch.tensor([1.0, 1.0, 0.0, 0.0]), atol=1e-5, rtol=1e-5)
    raw_bad = raw.clone()
    raw_bad[0, 1:5] = symmetric_quaternion(q[0]) + q[0]  # halfway between the two symmetric targets
    _, per_bad = vgn_loss(raw_bad, label, q, width)
    assert per_bad[0] - per[0] == pytest.approx(1 - np.sqrt(0.5), abs=1e-5)


def test_smoothed_quality_head_is_the_detectors_field():
    with torch.inference_mode():  # detection first: its cached smoothing matrix must serve autograd too
        smooth_quality(torch.zeros(G, G, G), 1.0)
    torch.manual_seed(0)
    net = VGNNet().eval()
    x = torch.randn(2, 1, G, G, G)
    index = torch.tensor([[0, 3, 4, 5], [1, 20, 21, 22], [1, 39, 0, 17]])
    fast = FoldedVGN(net)
    raw = head_outputs(fast, {"input": x, "index": index}, 0.0)
    smoothed = head_outputs(fast, {"input": x, "index": index}, 1.0)
    torch.testing.assert_close(smoothed[:, 1:], raw[:, 1:])  # orientation and width: unchanged
    smoothed[:, 0].sum().backward()  # the smoothed quality trains the network
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
    for row, (b, i, j, k) in enumerate(index.tolist()):
        quality = torch.sigmoid(fast.dense(fast.coarse_features(x[b:b + 1]), ("quality",))[0, 0])
        torch.testing.assert_close(torch.sigmoid(raw[row, 0]), quality[i, j, k], atol=1e-5, rtol=1e-4)
        expect = smooth_quality(quality, 1.0)[i, j, k]
        torch.testing.assert_close(torch.sigmoid(smoothed[row, 0]), expect, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("quality_sigma", [0.0, 1.0])
def test_training_decreases_loss(box_data, tmp_path, quality_sigma):
    # Full-batch steps on fixed data (no augmentation, no validation): each epoch is one Adam
    # step, so the logged epoch losses trace the optimisation itself.
    cfg = TrainConfig(epochs=6, batch_size=4, lr=1e-3, lr_schedule="constant", augment=False,
                      device="cpu", quality_sigma=quality_sigma)
    result = train([box_data], tmp_path / "vgn.pt", cfg, log=lambda line: None)
    losses = [h["train_loss"] for h in result.history]
    assert losses[-1] < 0.8 * losses[0], losses
    assert min(losses[-3:]) < min(losses[:3]), losses


def test_training_run_writes_curves_and_a_usable_checkpoint(box_data, box_val_data, tmp_path):
    cfg = TrainConfig(epochs=2, batch_size=2, device="cpu", seed=0)
    logs = []
    result = train([box_data], tmp_path / "vgn.pt", cfg, val_data=[box_val_data], log=logs.append)
    assert len(result.history) == 2
    assert result.counts["train"]["positives"] == result.counts["train"]["negatives"] > 0
    assert result.counts["train"]["scenes"] == 4 and result.counts["val"]["scenes"] == 2
    assert any("pos /" in line for line in logs)
    curves = json.loads(result.curves_json.read_text())
    assert {"train_loss", "val_loss", "val_accuracy", "val_precision", "val_recall", "epoch_s"} <= set(curves[0])
    assert result.curves_png.stat().st_size > 1000
    net, meta = load_checkpoint(result.checkpoint)
    assert meta["counts"] == result.counts
    assert meta["epoch"] == min(curves, key=lambda h: h["val_loss"])["epoch"]
    assert meta["val_data"] == [str(box_val_data.resolve())]
    values, weights, *_ = box_scene(np.random.default_rng(5))
    VGN(result.checkpoint).detect(values, weights, np.eye(4), VS)  # loads and runs end to end


def test_validation_data_must_be_other_data(box_data, tmp_path):
    with pytest.raises(InputError, match="both training and validation"):
        train([box_data], tmp_path / "vgn.pt", TrainConfig(device="cpu"), val_data=[box_data])


def test_an_interrupted_run_resumes_where_it_stopped(box_data, box_val_data, tmp_path):
    cfg = TrainConfig(epochs=2, batch_size=2, device="cpu", seed=0)
    whole = train([box_data], tmp_path / "whole.pt", cfg, val_data=[box_val_data], log=lambda line: None)
    first = train([box_data], tmp_path / "part.pt", TrainConfig(epochs=1, batch_size=2, device="cpu", seed=0),
                  val_data=[box_val_data], log=lambda line: None)
    assert len(first.history) == 1
    logs = []
    rest = train([box_data], tmp_path / "part.pt", cfg, val_data=[box_val_data], resume=True, log=logs.append)
    assert any("resumed" in line for line in logs)
    assert [h["epoch"] for h in rest.history] == [1, 2]
    for a, b in zip(whole.history, rest.history):  # the same run, interrupted or not
        assert a["train_loss"] == pytest.approx(b["train_loss"], rel=1e-5)
        assert a["val_loss"] == pytest.approx(b["val_loss"], rel=1e-5)
    with pytest.raises(InputError, match="lr"):
        train([box_data], tmp_path / "part.pt", TrainConfig(epochs=3, batch_size=2, lr=1e-2, device="cpu"),
              val_data=[box_val_data], resume=True)
    with pytest.raises(InputError, match="does not exist"):
        train([box_data], tmp_path / "never.pt", cfg, resume=True)


def test_narrow_band_training_and_an_init_of_the_other_mapping(box_data, tmp_path):
    cfg = TrainConfig(epochs=1, batch_size=4, device="cpu", input_mapping="narrow_band")
    result = train([box_data], tmp_path / "band.pt", cfg, log=lambda line: None)
    net, meta = load_checkpoint(result.checkpoint)
    assert net.input_mapping == "narrow_band" and meta["config"]["input_mapping"] == "narrow_band"
    # Fine-tuning a narrow-band network on the observed input keeps its weights, not its mapping.
    start = initial_network(TrainConfig(init_checkpoint=str(result.checkpoint)), torch.device("cpu"))
    assert start.input_mapping == "observed"
    for name, value in net.state_dict().items():
        torch.testing.assert_close(start.state_dict()[name], value, msg=name)
    with pytest.raises(InputError, match="input mapping"):
        TrainConfig(input_mapping="raw")


def test_cosine_schedule_decays_with_epochs_or_time():
    constant = TrainConfig(epochs=10, lr_schedule="constant")
    assert scheduled_lr(constant, 7, 1e9) == constant.lr
    cosine = TrainConfig(epochs=10, lr=1e-3, lr_schedule="cosine")
    assert scheduled_lr(cosine, 1, 0.0) == pytest.approx(1e-3)
    assert scheduled_lr(cosine, 6, 0.0) == pytest.approx(5e-4)  # halfway through the epochs
    timed = TrainConfig(epochs=1000, lr=1e-3, lr_schedule="cosine", time_limit_s=100.0)
    assert scheduled_lr(timed, 2, 50.0) == pytest.approx(5e-4)  # halfway through the time
    assert scheduled_lr(timed, 3, 150.0) == 0.0
    with pytest.raises(ConfigError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")


def test_bad_training_inputs(tmp_path):
    with pytest.raises(InputError, match="no manifest"):
        train([tmp_path], tmp_path / "x.pt", TrainConfig(device="cpu"))
    with pytest.raises(InputError, match=".pt"):
        train([tmp_path], tmp_path / "x.ckpt", TrainConfig(device="cpu"))
    with pytest.raises(ConfigError, match="batch_size"):
        TrainConfig(batch_size=0)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_training_on_cuda(box_data, tmp_path):
    cfg = TrainConfig(epochs=2, batch_size=2, device="cuda")
    result = train([box_data], tmp_path / "vgn.pt", cfg, log=lambda line: None)
    assert len(result.history) == 2 and np.isfinite(result.history[-1]["train_loss"])
    _, meta = load_checkpoint(result.checkpoint)
    assert meta["device"].startswith("cuda")


def test_fine_tuning_starts_from_the_init_checkpoint(box_data, tmp_path):
    cfg = TrainConfig(epochs=1, batch_size=4, device="cpu", seed=0)
    first = train([box_data], tmp_path / "first.pt", cfg, log=lambda line: None).checkpoint
    saved, _ = load_checkpoint(first)
    tuned = TrainConfig(epochs=1, batch_size=4, device="cpu", seed=1,
                        init_checkpoint=str(first))
    start = initial_network(tuned, torch.device("cpu"))
    for name, value in saved.state_dict().items():
        torch.testing.assert_close(start.state_dict()[name], value, msg=name)
    torch.manual_seed(1)
    fresh = initial_network(TrainConfig(seed=1), torch.device("cpu"))
    assert any(not torch.equal(fresh.state_dict()[k], v) for k, v in saved.state_dict().items())
    result = train([box_data], tmp_path / "tuned.pt", tuned, log=lambda line: None)
    _, meta = load_checkpoint(result.checkpoint)
    assert meta["config"]["init_checkpoint"] == str(first)


def test_missing_init_checkpoint_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="init_checkpoint .*missing.pt is not a file"):
        TrainConfig(init_checkpoint=str(tmp_path / "missing.pt"))
