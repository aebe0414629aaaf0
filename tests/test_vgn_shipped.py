"""The shipped VGN weights, executed for real: first grasps on seeded one- and two-object scenes.

Bar, from measurement (2026-12-13, the weights of docs/model/model_card_v2.md): of 24 fixed scenes of
the test split, 20 gave a grasp above VGN's threshold 0.9 (after the sigma = 1 smoothing) and 15
of those first grasps lifted their object (75 %; one object: 6 of 8, two objects: 9 of 12). The
test asks for at least 17 attempts and a success rate of at least 65 %: most first grasps
succeed, with a little slack for another CPU's rounding.
"""

import numpy as np
import pytest
import torch

from nbv_mj.geometry import Intrinsics, make_pose
from nbv_mj.grasping.detection import VGN, DetectionConfig
from nbv_mj.paths import asset_path
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.scenes.generate import SceneConfig, generate_packed
from nbv_mj.training.clutter import ClutterConfig, clutter_views
from nbv_mj.training.grasp_trial import GraspWorld, TrialConfig
from nbv_mj.training.rig import CAMERA, camera_hook, fuse_views
from nbv_mj.workspace import WORKSPACE

THRESHOLD = DetectionConfig().threshold  # 0.9, the paper's


@pytest.mark.skipif(not asset_path("weights", "vgn.pt").exists(), reason="no shipped weights")
def test_shipped_weights_succeed_on_most_first_grasps():
    torch.set_num_threads(1)
    models = load_object_set("test")
    by_name = {m.name: m for m in models}
    vgn = VGN()
    intr = Intrinsics()
    T_base_task = make_pose(np.eye(3), WORKSPACE.lower)
    attempts = successes = 0
    for count in (1, 2):
        for seed in range(12):
            scene = generate_packed(models, 1000 + seed, "test", SceneConfig(min_objects=count, max_objects=count))
            world = GraspWorld(scene, by_name, TrialConfig(), intr, extra_hooks=(camera_hook(intr),))
            with DepthCamera(world.model, CAMERA, intr) as camera:
                tsdf = fuse_views(world, camera, clutter_views(ClutterConfig()), intr)
            grasps = vgn.detect(tsdf.values, tsdf.weights, T_base_task, tsdf.voxel_size,
                                DetectionConfig(threshold=THRESHOLD))
            if not grasps:
                continue
            world.reset()
            attempts += 1
            successes += world.trial(grasps[0].T_base_tcp).success
    assert attempts >= 17, f"only {attempts} of 24 scenes gave a grasp above {THRESHOLD}"
    assert successes / attempts >= 0.65, f"{successes}/{attempts} first grasps succeeded"
