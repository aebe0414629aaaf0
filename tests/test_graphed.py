"""Detection's fixed-shape form (what CUDA captures as a graph) finds the grasps of the sparse
CPU path; on CUDA the captured graph gives its eager results and refreshes them per call."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from nbv_mj.errors import InputError
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.conventions import AUTHORS_VGN
from nbv_mj.grasping.detection import VGN, DensePass, Detection, DetectionConfig, grasps_from_rows
from nbv_mj.grasping.graphed import DenseDetection, GraphedDetection, _ranked_rows, dense_detection, read_ranked
from nbv_mj.grasping.postprocess import ranked_maxima
from nbv_mj.grasping.network import VGNNet

os.environ.setdefault("MUJOCO_GL", "egl")
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")


@pytest.fixture(scope="module")
def scene():
    from nbv_mj.testing.box_scene import fuse_box_scene

    fused = fuse_box_scene(resolution=40, n_views=2)
    return (torch.from_numpy(np.array(fused.volume.values)), torch.from_numpy(np.array(fused.volume.weights)),
            fused.T_base_task, fused.volume.voxel_size)


def _random_net(mapping: str = "observed") -> VGNNet:
    torch.manual_seed(0)
    net = VGNNet(mapping)
    with torch.no_grad():  # many voxels pass the threshold; widths spread across the filter's bounds
        net.heads["quality"].bias.fill_(2.5)
        net.heads["width"].bias.fill_(6.0)
    return net


@pytest.fixture(scope="module")
def authors_checkpoint(tmp_path_factory):
    """A random network read by the authors' conventions (narrow band, VGN's mask, finger base)."""
    return save_checkpoint(tmp_path_factory.mktemp("authors") / "authors.pt", _random_net("narrow_band"),
                           conventions=AUTHORS_VGN)


def _networks(authors_checkpoint):
    return {"shipped": VGN(None, "cpu"), "random": VGN.from_network(_random_net()),
            "authors": VGN(authors_checkpoint, "cpu")}


CONFIGS = (DetectionConfig(threshold=0.5), DetectionConfig(threshold=0.6, max_width=0.05, nms_window=3),
           DetectionConfig(threshold=0.9, sigma=0.0, interior_dilation=0, max_grasps=3))


@pytest.mark.parametrize("name", ["shipped", "random", "authors"])
def test_dense_form_finds_the_sparse_paths_grasps(scene, authors_checkpoint, name: str) -> None:
    vgn = _networks(authors_checkpoint)[name]
    values, weights, T_base_task, vs = scene
    for config in CONFIGS:
        detection = vgn.detect_with_quality(values, weights, T_base_task, vs, config)
        expected, grid = detection.grasps, detection.quality
        with torch.inference_mode():
            dense = dense_detection(vgn.folded, values, weights, vgn.conventions, config, vs)
            got = grasps_from_rows(read_ranked(dense, config)[1], T_base_task, vs, vgn.conventions)
        # the pictures' best grasp in a region, read from the dense heads as from the sparse ones
        from_dense = Detection(got, grid, DensePass(dense.smoothed, dense.rotation, dense.width, T_base_task, vs,
                                                    config, vgn.conventions))
        region = (slice(10, 30), slice(10, 30), slice(0, 20))
        for accept in (lambda g: True, lambda g: g.T_base_tcp[0, 0] < 0):
            a, b = from_dense.best_where(accept, region), detection.best_where(accept, region)
            assert (a is None) == (b is None) and (a is not None or name == "authors")
            if a is not None:
                assert a.voxel == b.voxel and a.quality == pytest.approx(b.quality, abs=1e-6)
                np.testing.assert_allclose(a.T_base_tcp, b.T_base_tcp, atol=1e-5)
        assert len(expected) > 0
        assert [g.voxel for g in got] == [g.voxel for g in expected]
        for a, b in zip(got, expected):
            assert a.quality == pytest.approx(b.quality, abs=1e-5)
            assert a.width == pytest.approx(b.width, abs=1e-5)
            np.testing.assert_allclose(a.T_base_tcp, b.T_base_tcp, atol=1e-5)
        np.testing.assert_allclose(dense.smoothed.numpy(), grid.smoothed, atol=1e-6)
        np.testing.assert_array_equal(dense.surface.numpy(), grid.surface)
        lo, hi, w_lo, w_hi = dense.summary[:4].tolist()
        assert (lo, hi, w_lo, w_hi) == (values.min().item(), values.max().item(), weights.min().item(),
                                        weights.max().item())


def test_the_rows_rank_the_maxima_as_ranked_maxima_does() -> None:
    # Few distinct qualities, so most maxima tie: the rows must break ties in index order too.
    gen = torch.Generator().manual_seed(3)
    quality = torch.randint(0, 4, (40, 40, 40), generator=gen).float() / 4
    maxima = torch.rand((40, 40, 40), generator=gen) < 0.05
    quality[maxima & (quality == 0)] = 0.25
    rotation = torch.nn.functional.normalize(torch.randn((4, 40, 40, 40), generator=gen), dim=0)
    width = torch.rand((40, 40, 40), generator=gen) * 0.08
    extrema = torch.tensor([-1.0, 1.0, 0.0, 2.0])
    summary = torch.cat([extrema, maxima.sum()[None].float()])
    dense = DenseDetection(quality, maxima, quality, maxima, rotation, width, summary,
                           _ranked_rows(quality, maxima, rotation, width))
    for config in (DetectionConfig(), DetectionConfig(max_grasps=7)):
        got_extrema, rows = read_ranked(dense, config)
        idx, score = ranked_maxima(quality, config, maxima)
        assert got_extrema == extrema.tolist()
        assert len(rows) == len(idx) == min(int(maxima.sum()), config.max_grasps or len(quality.reshape(-1)))
        np.testing.assert_array_equal(rows[:, :3], idx.numpy())
        np.testing.assert_array_equal(rows[:, 7], score.numpy())
        i, j, k = idx.T
        np.testing.assert_array_equal(rows[:, 3:7], rotation[:, i, j, k].T.numpy())
        np.testing.assert_array_equal(rows[:, 8], width[i, j, k].numpy())


@needs_cuda
@pytest.mark.cuda
@pytest.mark.parametrize("name", ["shipped", "authors"])
def test_the_graph_replays_the_eager_detection(scene, authors_checkpoint, name: str) -> None:
    values, weights, T_base_task, vs = scene
    vgn = VGN(authors_checkpoint if name == "authors" else None, "cuda")
    config = DetectionConfig(threshold=0.5)
    v, w = values.cuda(), weights.cuda()
    with torch.inference_mode():
        graphed = GraphedDetection(vgn.folded, vgn.conventions, config, vs, torch.device("cuda"))
        for scale in (1.0, 0.5, 1.0):  # a second input must not see the first one's results
            rows, smoothed, surface = graphed(v * scale, w)
            dense = dense_detection(vgn.folded, v * scale, w, vgn.conventions, config, vs)
            expected = read_ranked(dense, config)[1]
            assert len(rows) == len(expected) > 0
            np.testing.assert_array_equal(rows[:, :3], expected[:, :3])
            np.testing.assert_allclose(rows, expected, atol=1e-6, rtol=0)
            torch.testing.assert_close(smoothed, dense.smoothed, atol=1e-6, rtol=0)
            assert torch.equal(surface, dense.surface)
        with pytest.raises(InputError, match="NaN"):
            graphed(torch.full_like(v, float("nan")), w)
        with pytest.raises(InputError, match="shape"):
            graphed(v[:20], w[:20])
