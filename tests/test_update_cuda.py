"""The whole nbv update on CUDA (TSDF, VGN, its post-processing, the stop test and the gain on the
GPU) decides as the CPU path does, update by update, on a recorded episode.

Skipped where torch or Warp finds no CUDA device.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch
import warp as wp

from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.policies.policy import NextBestViewPolicy
from nbv_mj.testing.recorded_episode import decision_key, record_episode

os.environ.setdefault("MUJOCO_GL", "egl")
if not torch.cuda.is_available() or wp.get_cuda_device_count() == 0:
    pytest.skip("no CUDA device: torch or Warp finds none", allow_module_level=True)

pytestmark = pytest.mark.cuda


@pytest.fixture(scope="module")
def episode():
    return record_episode(seed=1)


@pytest.fixture
def ieee_convolutions(monkeypatch):
    # cuDNN convolutions default to TF32 (quality within ~2e-3 of the CPU's, test_network); the
    # pipeline's own agreement is checked in full fp32.
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", False)


def _policy(device: str, stopping: str) -> NextBestViewPolicy:
    return NextBestViewPolicy(PolicyConfig(device=device, stopping=stopping), VGN(None, device), robot_only_ik())


@pytest.mark.parametrize("stopping", ["paper", "reference"])
def test_update_on_cuda_matches_cpu(episode, stopping: str, ieee_convolutions) -> None:
    cpu, gpu = _policy("cpu", stopping), _policy("cuda", stopping)
    episode.activate(cpu)
    episode.activate(gpu)
    np.testing.assert_array_equal(gpu.candidates, cpu.candidates)
    grasps, voxel = 0, (0, 0, 0)
    for frame, q in episode.frames:
        a, b = cpu.update(frame, q), gpu.update(frame, q)
        assert decision_key(b) == decision_key(a)
        assert gpu.map.tsdf.values_torch().is_cuda  # the grid stayed on the device
        np.testing.assert_allclose(gpu.map.tsdf.values, cpu.map.tsdf.values, atol=1e-5, rtol=0)
        if a.trace is None:
            continue
        ta, tb = a.trace, b.trace
        assert tb.grid.smoothed_torch.is_cuda and tb.grid.surface_torch.is_cuda
        np.testing.assert_array_equal(tb.grid.surface, ta.grid.surface)
        np.testing.assert_allclose(tb.grid.smoothed, ta.grid.smoothed, atol=1e-4, rtol=0)
        assert [g.voxel for g in tb.grasps] == [g.voxel for g in ta.grasps]
        for ga, gb in zip(ta.grasps, tb.grasps):
            assert gb.quality == pytest.approx(ga.quality, abs=1e-4)
            assert gb.width == pytest.approx(ga.width, abs=1e-4)
            np.testing.assert_allclose(gb.T_base_tcp, ga.T_base_tcp, atol=1e-4)
        grasps += len(ta.grasps)
        voxel = ta.grasps[0].voxel if ta.grasps else voxel
        if ta.view_gains is not None:
            np.testing.assert_array_equal(tb.view_gains, ta.view_gains)
            assert tb.chosen_view == ta.chosen_view
    assert grasps > 0  # the episode exercised the post-processing
    assert len(gpu.history) == len(cpu.history)
    assert gpu.history.mean_at(voxel) == pytest.approx(cpu.history.mean_at(voxel), abs=1e-4)
