"""The kernels on CUDA give the CPU backend's results: TSDF within 1e-5, identical gains and masks.

Skipped where Warp finds no CUDA device.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import warp as wp

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, look_at
from nbv_mj.kernels import TSDFVolume, numpy_tsdf, rear_side_gain
from nbv_mj.kernels import reference as ref

os.environ.setdefault("MUJOCO_GL", "egl")
if wp.get_cuda_device_count() == 0:
    pytest.skip("no CUDA device: Warp reports wp.get_cuda_device_count() == 0", allow_module_level=True)

pytestmark = pytest.mark.cuda
CAMERA = Intrinsics()


def _views(centre: np.ndarray, n: int = 16) -> np.ndarray:
    angles = np.arange(n) * 2 * np.pi / n
    eyes = centre + np.stack([0.4 * np.cos(angles), 0.4 * np.sin(angles), np.linspace(0.1, 0.4, n)], axis=1)
    return np.stack([look_at(e, centre) for e in eyes])


def test_tsdf_cuda_matches_cpu_and_reference() -> None:
    rng = np.random.default_rng(0)
    cpu, gpu = TSDFVolume(resolution=80, device="cpu"), TSDFVolume(resolution=80, device="cuda")
    uploaded = TSDFVolume(resolution=80, device="cuda")  # numpy depth, checked on the device
    values = weights = np.zeros((80,) * 3, np.float32)
    for T in _views(np.full(3, 0.15), 4):
        depth = rng.uniform(0.3, 0.6, (CAMERA.height, CAMERA.width)).astype(np.float32)
        depth[rng.uniform(size=depth.shape) < 0.1] = np.nan
        cpu.integrate(depth, CAMERA, T)
        gpu.integrate(wp.array(depth, dtype=wp.float32, device="cuda"), CAMERA, T)  # zero-copy path
        uploaded.integrate(depth, CAMERA, T)
        values, weights = numpy_tsdf.integrate(values, weights, depth, CAMERA, T, cpu.voxel_size, cpu.truncation)
    np.testing.assert_allclose(gpu.values, cpu.values, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(gpu.weights, cpu.weights)
    np.testing.assert_allclose(gpu.values, values, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(uploaded.values, gpu.values)
    np.testing.assert_array_equal(uploaded.weights, gpu.weights)
    with pytest.raises(InputError, match="millimetres"):
        uploaded.integrate(np.full((CAMERA.height, CAMERA.width), 450.0, np.float32), CAMERA, np.eye(4))
    with pytest.raises(InputError, match="negative"):
        uploaded.integrate(np.full((CAMERA.height, CAMERA.width), -0.5, np.float32), CAMERA, np.eye(4))
    np.testing.assert_array_equal(uploaded.values, gpu.values)  # a rejected image changes nothing
    assert gpu.values_torch().is_cuda and gpu.values_torch().data_ptr() == gpu.values_wp.ptr


@pytest.mark.parametrize("downsample, band", [(10, np.inf), (1, np.inf), (10, 0.98), (1, 0.98)])
def test_gain_cuda_matches_cpu(downsample: float, band: float) -> None:
    from nbv_mj.testing.box_scene import fuse_box_scene

    cpu = fuse_box_scene(resolution=40, n_views=2, device="cpu")
    gpu = fuse_box_scene(resolution=40, n_views=2, device="cuda")
    np.testing.assert_allclose(gpu.volume.values, cpu.volume.values, atol=1e-5, rtol=0)
    views = np.concatenate([cpu.candidates, _views((cpu.bbox_min + cpu.bbox_max) / 2)])
    args = (cpu.volume.voxel_size, views, cpu.intrinsics, downsample, cpu.bbox_min, cpu.bbox_max)
    # Same grid on both devices, so any difference comes from the kernel alone.
    values = wp.array(cpu.volume.values, dtype=wp.float32, device="cuda")
    weights = wp.array(cpu.volume.weights, dtype=wp.float32, device="cuda")
    g_gpu, m_gpu = rear_side_gain(values, weights, *args, return_masks=True, band=band)
    g_cpu, m_cpu = rear_side_gain(cpu.volume.values, cpu.volume.weights, *args, return_masks=True, band=band)
    np.testing.assert_array_equal(g_gpu, g_cpu)
    np.testing.assert_array_equal(m_gpu, m_cpu)
    assert g_gpu.max() > 0
    if downsample == 10:
        g_ref, _ = ref.rear_side_gain(cpu.volume.values, cpu.volume.weights, *args, (CAMERA.near, CAMERA.far),
                                      band=band)
        np.testing.assert_array_equal(g_gpu, g_ref)
    unclipped = rear_side_gain(values, weights, *args, clip_to_box=False, band=band)
    np.testing.assert_array_equal(unclipped, g_gpu)


def test_mismatched_devices() -> None:
    values = wp.zeros((8, 8, 8), dtype=wp.float32, device="cpu")
    weights = wp.zeros((8, 8, 8), dtype=wp.float32, device="cuda")
    views = _views(np.full(3, 0.2), 2)
    with pytest.raises(InputError, match="mismatched"):
        rear_side_gain(values, weights, 0.05, views, CAMERA, 10, [0.1] * 3, [0.3] * 3)
    with pytest.raises(InputError, match="mismatched"):
        rear_side_gain(values, values, 0.05, views, CAMERA, 10, [0.1] * 3, [0.3] * 3, device="cuda")
    with pytest.raises(InputError, match="mismatched"):
        TSDFVolume(resolution=8, device="cuda").integrate(
            wp.zeros((480, 640), dtype=wp.float32, device="cpu"), CAMERA, np.eye(4))


def test_hand_check_cuda_matches_cpu() -> None:
    from nbv_mj.geometry import make_pose
    from nbv_mj.kernels.hand_clearance import HandClearance
    from nbv_mj.policies.hand_path import open_hand_points
    from nbv_mj.testing.box_scene import fuse_box_scene

    scene = fuse_box_scene(resolution=40, n_views=2, device="cpu")
    values, weights = np.array(scene.volume.values), np.array(scene.volume.weights)
    v_gpu, w_gpu = (wp.array(a, dtype=wp.float32, device="cuda") for a in (values, weights))
    cpu, gpu = HandClearance(open_hand_points(), "cpu"), HandClearance(open_hand_points(), "cuda")
    rng = np.random.default_rng(0)
    down = np.diag([1.0, -1.0, -1.0])
    answers = []
    for _ in range(40):  # top-down hands over the boxes at random heights: some block, some not
        poses = np.stack([make_pose(down, [*rng.uniform(0.05, 0.25, 2), z]) for z in rng.uniform(0.02, 0.2, 3)])
        a = cpu.blocked(values, weights, scene.volume.voxel_size, scene.volume.truncation, poses, 0.015)
        b = gpu.blocked(v_gpu, w_gpu, scene.volume.voxel_size, scene.volume.truncation, poses, 0.015)
        assert a == b
        answers.append(a)
    assert any(answers) and not all(answers)


def test_a_readback_reuses_its_pinned_buffer_and_sees_each_new_result() -> None:
    from nbv_mj.kernels._readback import Readback

    a = wp.zeros(5, dtype=wp.int32, device="cuda")
    read = Readback(a)
    for fill in (3, 7):  # the second read must not return the first one's values
        a.fill_(fill)
        out = read()
        assert out is read.view and np.all(out == fill)
