"""VGN network: architecture, conventions, the folded fast path, its input and device."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping import checkpoint as ckpt
from nbv_mj.grasping.detection import VGN
from nbv_mj.grasping.network import (
    FoldedVGN,
    check_tsdf,
    fold_upsampled_conv,
    parity_windows,
    pixel_shuffle3d,
    resolve_device,
    tsdf_to_network_input,
)

G = 40


def test_parameter_count_matches_vgn(untrained_net):
    n = sum(p.numel() for p in untrained_net.parameters())
    assert n == 313_238
    assert abs(n - 313_000) / 313_000 < 0.03


def test_forward_shapes_ranges_and_unit_quaternions(untrained_net):
    x = torch.rand(2, 1, G, G, G)
    with torch.no_grad():
        q, rot, w = untrained_net(x)
    assert q.shape == (2, G, G, G) and rot.shape == (2, 4, G, G, G) and w.shape == (2, G, G, G)
    assert float(q.min()) >= 0 and float(q.max()) <= 1
    torch.testing.assert_close(rot.norm(dim=1), torch.ones(2, G, G, G))


def test_folded_network_equals_plain(untrained_net):
    x = torch.rand(2, 1, G, G, G)
    fast = FoldedVGN(untrained_net)
    with torch.no_grad():
        for a, b in zip(untrained_net(x), fast(x)):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)
        # Sparse heads at voxels equal the dense heads gathered there.
        dense = untrained_net.head_logits(untrained_net.trunk(x))
        idx = torch.stack([torch.randint(0, 2, (64,)), *torch.randint(0, G, (3, 64))], dim=1)
        idx[-1] = idx[-2]  # a repeated voxel
        gathered = dense[idx[:, 0], :, idx[:, 1], idx[:, 2], idx[:, 3]]
        sparse = fast.heads_at(fast.coarse_features(x), idx)
        torch.testing.assert_close(sparse, gathered, atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(fast.heads_at(fast.coarse_features(x), idx, ("width", "quality")),
                                   gathered[:, [5, 0]], atol=1e-5, rtol=1e-4)


def test_folded_network_is_differentiable_like_plain(untrained_net):
    x = torch.rand(1, 1, G, G, G)
    idx = torch.tensor([[0, 5, 6, 7], [0, 20, 21, 3]])
    grads = []
    for use_fold in (False, True):
        untrained_net.zero_grad()
        if use_fold:
            fast = FoldedVGN(untrained_net)
            out = fast.heads_at(fast.coarse_features(x), idx)
        else:
            d = untrained_net.head_logits(untrained_net.trunk(x))
            out = d[idx[:, 0], :, idx[:, 1], idx[:, 2], idx[:, 3]]
        out.square().sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in untrained_net.parameters()]))
    torch.testing.assert_close(grads[1], grads[0], atol=1e-4, rtol=1e-3)
    untrained_net.zero_grad()


def test_fold_of_upsampled_conv_is_exact():
    torch.manual_seed(1)
    conv = torch.nn.Conv3d(3, 2, 5, padding=2)
    x = torch.rand(1, 3, 6, 6, 6)
    w, b = fold_upsampled_conv(conv.weight.detach(), conv.bias.detach())
    with torch.no_grad():
        ref = conv(torch.nn.functional.interpolate(x, scale_factor=2, mode="nearest"))
        got = pixel_shuffle3d(torch.nn.functional.conv3d(x, w, b, padding=1))
    torch.testing.assert_close(got, ref, atol=1e-5, rtol=1e-5)


def test_fold_of_upsampled_kernel3_conv_is_exact():
    torch.manual_seed(2)
    conv = torch.nn.Conv3d(3, 2, 3, padding=1)
    x = torch.rand(1, 3, 5, 6, 7)
    w, b = fold_upsampled_conv(conv.weight.detach(), conv.bias.detach())
    assert w.shape == (16, 3, 2, 2, 2)
    with torch.no_grad():
        ref = conv(torch.nn.functional.interpolate(x, scale_factor=2, mode="nearest"))
        got = pixel_shuffle3d(parity_windows(torch.nn.functional.conv3d(x, w, b, padding=1)))
    torch.testing.assert_close(got, ref, atol=1e-5, rtol=1e-5)
    with pytest.raises(InputError, match="kernel-5 or kernel-3"):
        fold_upsampled_conv(torch.zeros(2, 3, 4, 4, 4), torch.zeros(2))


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
    with pytest.raises(InputError, match="'tpu' is not a torch device"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA"):
            resolve_device("cuda")


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu(untrained_net, tmp_path):
    path = ckpt.save_checkpoint(tmp_path / "vgn.pt", untrained_net)
    v = np.random.default_rng(0).uniform(-1, 1, (G, G, G)).astype(np.float32)
    w = np.ones_like(v)
    a, b = VGN(path, "cpu").predict(v, w), VGN(path, "cuda").predict(v, w)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=2e-3)
