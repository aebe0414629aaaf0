"""Warp kernels against the numpy references on depth rendered in the project's own scenes.

A generated packed scene of the test split, the wrist camera's initial view plus a view from
the NBV hemisphere (reached by moving the camera body's pose in the model), fused into the
policy's target-centred cube; then the 16 candidate views' rear-side gains.
"""

import numpy as np

from nbv_mj.geometry import Intrinsics, invert
from nbv_mj.kernels import numpy_tsdf, reference
from nbv_mj.kernels.information_gain import rear_side_gain
from nbv_mj.kernels.tsdf import TSDFVolume
from nbv_mj.planning.views import ViewSphere
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.scene_map import task_frame
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import select_target


def test_fusion_and_gain_match_the_references_in_a_generated_scene():
    intr = Intrinsics.centred(160, 120, fx=135.0)  # 1/4 resolution: the reference is slow
    scene, models = make_scene("packed", 6, "test")
    sim = Simulation(scene, models, intrinsics=intr)
    robot = SimRobot(sim)
    target = select_target(sim, robot.camera)
    config = PolicyConfig()
    T_base_task = task_frame(target.bbox_min, target.bbox_max, config.tsdf_size, config.task_floor_offset)
    volume = TSDFVolume(config.tsdf_size, config.tsdf_resolution)
    values = np.zeros((40, 40, 40), np.float32)
    weights = np.zeros((40, 40, 40), np.float32)
    frames = [robot.depth_frame()]
    robot.command_camera_twist(np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]), 1.0)  # a second, shifted view
    frames.append(robot.depth_frame())
    robot.camera.close()
    for f in frames:
        T_task_cam = invert(T_base_task) @ f.T_base_cam
        volume.integrate(f.depth, f.intrinsics, T_task_cam)
        values, weights = numpy_tsdf.integrate(values, weights, f.depth, f.intrinsics, T_task_cam,
                                              volume.voxel_size, volume.truncation)
    np.testing.assert_allclose(volume.values, values, atol=1e-5)
    np.testing.assert_array_equal(volume.weights, weights)
    assert (weights > 0).mean() > 0.05 and (values[weights > 0] < 0).any()  # a real, non-trivial TSDF

    views = ViewSphere.around(target.bbox_min, target.bbox_max).candidates()
    T_task_cams = invert(T_base_task)[None] @ views
    lo, hi = target.bbox_min - T_base_task[:3, 3], target.bbox_max - T_base_task[:3, 3]
    gains = rear_side_gain(volume.values, volume.weights, volume.voxel_size, T_task_cams, intr, 2.0, lo, hi,
                           (intr.near, 1.0))
    ref_gains, _ = reference.rear_side_gain(values, weights, volume.voxel_size, T_task_cams, intr, 2.0, lo, hi,
                                            (intr.near, 1.0))
    np.testing.assert_array_equal(gains, ref_gains)
    assert gains.sum() > 0  # the views do reveal hidden target voxels here
