"""VGN network: architecture, conventions, the folded fast path, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping import checkpoint as ckpt
from nbv_mj.grasping import detection
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.network import (
    ARCHITECTURE,
    FoldedVGN,
    VGNNet,
    check_tsdf,
    fold_upsampled_conv,
    pixel_shuffle3d,
    resolve_device,
    tsdf_to_network_input,
)

G = 40


@pytest.fixture(scope="module")
def net() -> VGNNet:
    torch.manual_seed(0)
    return VGNNet().eval()


def test_parameter_count_matches_vgn(net):
    n = sum(p.numel() for p in net.parameters())
    assert n == 313_238
    assert abs(n - 313_000) / 313_000 < 0.03


def test_forward_shapes_ranges_and_unit_quaternions(net):
    x = torch.rand(2, 1, G, G, G)
    with torch.no_grad():
        q, rot, w = net(x)
    assert q.shape == (2, G, G, G) and rot.shape == (2, 4, G, G, G) and w.shape == (2, G, G, G)
    assert float(q.min()) >= 0 and float(q.max()) <= 1
    torch.testing.assert_close(rot.norm(dim=1), torch.ones(2, G, G, G))


def test_folded_network_equals_plain(net):
    x = torch.rand(2, 1, G, G, G)
    fast = FoldedVGN(net)
    with torch.no_grad():
        for a, b in zip(net(x), fast(x)):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)
        # Sparse heads at voxels equal the dense heads gathered there.
        dense = net.head_logits(net.trunk(x))
        idx = torch.stack([torch.randint(0, 2, (64,)), *torch.randint(0, G, (3, 64))], dim=1)
        idx[-1] = idx[-2]  # a repeated voxel
        gathered = dense[idx[:, 0], :, idx[:, 1], idx[:, 2], idx[:, 3]]
        sparse = fast.heads_at(fast.coarse_features(x), idx)
        torch.testing.assert_close(sparse, gathered, atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(fast.heads_at(fast.coarse_features(x), idx, ("width", "quality")),
                                   gathered[:, [5, 0]], atol=1e-5, rtol=1e-4)


def test_folded_network_is_differentiable_like_plain(net):
    x = torch.rand(1, 1, G, G, G)
    idx = torch.tensor([[0, 5, 6, 7], [0, 20, 21, 3]])
    grads = []
    for use_fold in (False, True):
        net.zero_grad()
        if use_fold:
            fast = FoldedVGN(net)
            out = fast.heads_at(fast.coarse_features(x), idx)
        else:
            d = net.head_logits(net.trunk(x))
            out = d[idx[:, 0], :, idx[:, 1], idx[:, 2], idx[:, 3]]
        out.square().sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in net.parameters()]))
    torch.testing.assert_close(grads[1], grads[0], atol=1e-4, rtol=1e-3)
    net.zero_grad()


def test_fold_of_upsampled_conv_is_exact():
    torch.manual_seed(1)
    conv = torch.nn.Conv3d(3, 2, 5, padding=2)
    x = torch.rand(1, 3, 6, 6, 6)
    w, b = fold_upsampled_conv(conv.weight.detach(), conv.bias.detach())
    with torch.no_grad():
        ref = conv(torch.nn.functional.interpolate(x, scale_factor=2, mode="nearest"))
        got = pixel_shuffle3d(torch.nn.functional.conv3d(x, w, b, padding=1))
    torch.testing.assert_close(got, ref, atol=1e-5, rtol=1e-5)


def test_input_mapping():
    values = np.array([-1.0, 0.0, 1.0, 0.3], dtype=np.float32)
    weights = np.array([1.0, 2.0, 1.0, 0.0], dtype=np.float32)
    np.testing.assert_allclose(tsdf_to_network_input(values, weights), [0.0, 0.5, 1.0, 0.0])
    got = tsdf_to_network_input(torch.from_numpy(values), torch.from_numpy(weights))
    np.testing.assert_allclose(got.numpy(), [0.0, 0.5, 1.0, 0.0])


def test_narrow_band_input_keeps_only_the_observed_truncation_band():
    # VGN's grid: observed voxels with -0.98 <= v < 0.98 carry (v + 1) / 2; free space, the far
    # inside and unknown space are all 0.
    values = np.array([-1.0, -0.98, -0.5, 0.0, 0.97, 0.98, 1.0, 0.3], dtype=np.float32)
    weights = np.array([1, 1, 1, 2, 1, 1, 1, 0], dtype=np.float32)
    expect = [0.0, 0.01, 0.25, 0.5, 0.985, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(tsdf_to_network_input(values, weights, "narrow_band"), expect, atol=1e-6)
    got = tsdf_to_network_input(torch.from_numpy(values), torch.from_numpy(weights), "narrow_band")
    np.testing.assert_allclose(got.numpy(), expect, atol=1e-6)


def test_a_checkpoint_carries_its_input_mapping(tmp_path, monkeypatch):
    path = ckpt.save_checkpoint(tmp_path / "band.pt", VGNNet("narrow_band"))
    net, _ = ckpt.load_checkpoint(path)
    assert net.input_mapping == "narrow_band"
    assert ckpt.load_checkpoint(ckpt.save_checkpoint(tmp_path / "obs.pt", VGNNet()))[0].input_mapping == "observed"
    assert ckpt.load_checkpoint()[0].input_mapping == "observed"  # the shipped weights predate the option
    seen = []
    real = detection.tsdf_to_network_input
    monkeypatch.setattr(detection, "tsdf_to_network_input",
                        lambda v, w, mapping="observed": seen.append(mapping) or real(v, w, mapping))
    values = np.zeros((G, G, G), np.float32)
    weights = np.ones_like(values)
    VGN(path).predict(values, weights)
    assert seen == ["narrow_band"]  # detection feeds the input the network was trained on
    with pytest.raises(InputError, match="input mapping"):
        VGNNet("raw")


@pytest.mark.parametrize("bad, match", [
    (lambda v, w: (v[:39], w[:39]), "shape"),
    (lambda v, w: (v.astype(np.int32), w), "dtype"),
    (lambda v, w: (np.where(np.arange(G)[:, None, None] == 3, np.nan, v).astype(np.float32), w), "NaN"),
    (lambda v, w: (v * 5, w), r"\[-1, 1\]"),
    (lambda v, w: (v, -w), ">= 0"),
    (lambda v, w: (v.tolist(), w), "numpy array"),
])
def test_bad_tsdf_is_rejected(bad, match):
    v = np.linspace(-1, 1, G**3, dtype=np.float32).reshape(G, G, G)
    w = np.ones_like(v)
    check_tsdf(v, w)
    with pytest.raises(InputError, match=match):
        check_tsdf(*bad(v, w))


def test_resolve_device():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")
    with pytest.raises(InputError):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA"):
            resolve_device("cuda")


def test_checkpoint_round_trip(net, tmp_path):
    path = ckpt.save_checkpoint(tmp_path / "sub" / "vgn.pt", net, {"epochs": 3, "note": "test"})
    loaded, meta = ckpt.load_checkpoint(path)
    assert meta == {"epochs": 3, "note": "test"}
    x = torch.rand(1, 1, G, G, G)
    with torch.no_grad():
        for a, b in zip(net(x), loaded(x)):
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    vgn = VGN(path)
    assert vgn.metadata["epochs"] == 3


def test_checkpoint_metadata_must_be_json(net, tmp_path):
    with pytest.raises(InputError, match="JSON"):
        ckpt.save_checkpoint(tmp_path / "x.pt", net, {"bad": object()})


def test_checkpoint_errors(net, tmp_path):
    good = ckpt.save_checkpoint(tmp_path / "good.pt", net)
    data = good.read_bytes()

    missing = tmp_path / "missing.pt"
    with pytest.raises(InputError, match="does not exist.*nbv-mj train") as e:
        ckpt.load_checkpoint(missing)
    assert str(missing) in str(e.value)

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="corrupt or truncated") as e:
        ckpt.load_checkpoint(truncated)
    assert str(truncated) in str(e.value)

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(InputError, match="corrupt or truncated"):
        ckpt.load_checkpoint(garbage)

    foreign = tmp_path / "foreign.pt"
    torch.save({"model": net.state_dict()}, foreign)
    with pytest.raises(InputError, match="not an nbv_mj VGN checkpoint"):
        ckpt.load_checkpoint(foreign)

    def variant(name: str, **changes) -> str:
        payload = torch.load(good, weights_only=True)
        payload.update(changes)
        torch.save(payload, tmp_path / name)
        return tmp_path / name

    with pytest.raises(InputError, match="version"):
        ckpt.load_checkpoint(variant("v2.pt", version=2))
    other_arch = dict(ARCHITECTURE, encoder=[[1, 8, 5], [8, 32, 3], [32, 64, 3]])
    with pytest.raises(InputError, match=r"another architecture.*encoder"):
        ckpt.load_checkpoint(variant("arch.pt", architecture=other_arch))
    state = {k: v for k, v in net.state_dict().items() if not k.startswith("heads.width")}
    with pytest.raises(InputError, match="do not fit"):
        ckpt.load_checkpoint(variant("state.pt", state_dict=state))
    with pytest.raises(InputError, match="directory"):
        ckpt.load_checkpoint(tmp_path)


def test_default_checkpoint_missing_says_how_to_get_it(monkeypatch, tmp_path):
    monkeypatch.setattr(ckpt, "default_checkpoint_path", lambda: tmp_path / "weights" / "vgn.pt")
    with pytest.raises(InputError, match="nbv-mj train"):
        VGN()
    assert ckpt.default_checkpoint_path().name == "vgn.pt"


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu(net, tmp_path):
    path = ckpt.save_checkpoint(tmp_path / "vgn.pt", net)
    v = np.random.default_rng(0).uniform(-1, 1, (G, G, G)).astype(np.float32)
    w = np.ones_like(v)
    a, b = VGN(path, "cpu").predict(v, w), VGN(path, "cuda").predict(v, w)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=2e-3)
