"""Grasp-data generation: single trials on a hand-made box, tiny seeded runs, resume, bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import ConfigError, InputError
from nbv_mj.geometry import make_pose
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.scenes.model import PlacedObject, Scene
from nbv_mj.training.datagen import DatagenConfig, best_yaw, generate_scene, run_datagen
from nbv_mj.training.dataset import (
    GraspDataset,
    dataset_counts,
    read_manifest,
    read_shard,
    shard_paths,
)
from nbv_mj.training.grasp_trial import GraspWorld, Outcome
from nbv_mj.training.rig import CAMERA, camera_hook, fuse_views, sample_views
from nbv_mj.workspace import WORKSPACE


@pytest.fixture(scope="module")
def box_world(box_set) -> GraspWorld:
    models = {m.name: m for m in load_object_set(box_set)}
    box = PlacedObject("object_0", "box_a", (0.5, 0.0, 0.0), (1, 0, 0, 0))
    scene = Scene("packed", 0, str(box_set), (box,), (0.0,) * 7)
    return GraspWorld(scene, models, extra_hooks=(camera_hook(DatagenConfig().intrinsics),))


# TCP x (closing) along world y, z (approach) straight down.
TOP_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def test_centred_top_down_grasp_on_box_succeeds(box_world):
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.0, 0.06]))  # 2 cm below the top face
    assert result.outcome == Outcome.SUCCESS
    assert result.width == pytest.approx(0.03, abs=2e-3)  # closes on box_a's 3 cm side (conftest)


def test_grasp_on_empty_space_fails(box_world):
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.12, 0.05]))
    assert result.outcome == Outcome.EMPTY and not result.success


def test_grasp_into_the_box_collides(box_world):
    # TCP 6 cm below the top face: the palm (4.5 cm behind the TCP) would be inside the box.
    result = box_world.trial(make_pose(TOP_DOWN, [0.5, 0.0, 0.02]))
    assert result.outcome == Outcome.COLLISION


def test_trials_are_independent(box_world):
    pose = make_pose(TOP_DOWN, [0.5, 0.0, 0.06])
    first = box_world.trial(pose)
    box_world.trial(make_pose(TOP_DOWN, [0.52, 0.0, 0.07]))
    assert box_world.trial(pose) == first


def test_free_yaws_on_top_and_next_to_the_table(box_world):
    yaws = 2 * np.pi * np.arange(12) / 12
    # From the top the box is at most 5.9 cm across: every yaw fits the 8 cm opening.
    assert box_world.free_yaws(make_pose(TOP_DOWN, [0.5, 0.0, 0.06]), yaws).all()
    # Approaching the box's side 1.5 cm above the table: the palm or a finger hits the table.
    side = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    assert not box_world.free_yaws(make_pose(side, [0.49, 0.0, 0.015]), yaws).any()


def test_best_yaw_picks_the_middle_of_the_longest_run():
    free = np.array([1, 0, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1], dtype=bool)  # longest run wraps: 7..11, 0
    assert best_yaw(free) == pytest.approx(2 * np.pi * 9.5 / 12)
    assert best_yaw(np.ones(12, dtype=bool)) == 0.0
    assert best_yaw(np.zeros(12, dtype=bool)) == 0.0


def test_tiny_run_writes_loadable_shards_and_resumes(datagen_config, tmp_path):
    out = tmp_path / "data"
    config = datagen_config(out)
    summary = run_datagen(config)
    assert summary["scenes"] == 2 and summary["grasps"] == 12
    assert sum(summary["outcomes"].values()) == 12
    shards = shard_paths(out)
    assert shards
    data = read_shard(shards[0])
    assert sorted(data["scene_id"].tolist()) == [0, 1]
    assert np.allclose(np.linalg.norm(data["grasp_quaternion"], axis=1), 1.0, atol=1e-4)
    assert np.all((data["grasp_position"] >= 0) & (data["grasp_position"] < 0.3))
    pos = data["grasp_label"] == 1
    assert np.all(data["grasp_width"][pos] > 0.002) and np.all(data["grasp_width"][~pos] == 0)
    assert data["tsdf_observed"].any() and (data["tsdf_values"] < 0).any()
    dataset = GraspDataset(out, balance=False)
    assert dataset.report.positives + dataset.report.negatives == 12

    again = run_datagen(config)  # resume: nothing left to do
    assert again["scenes"] == 0 and again["scenes_done_before"] == 2
    more = run_datagen(replace(config, grasps=18))  # extending the run adds scene 2 only
    assert more["scenes"] == 1 and more["scenes_done_before"] == 2
    ids = np.concatenate([read_shard(p)["scene_id"] for p in shard_paths(out)])
    assert sorted(ids.tolist()) == [0, 1, 2]
    with pytest.raises(InputError, match="different parameters"):
        run_datagen(replace(config, seed=4))


def test_scene_is_a_function_of_seed_and_id(box_set, datagen_config, tmp_path):
    config = datagen_config(tmp_path)
    models = load_object_set(box_set)
    a, b = generate_scene(1, config, models), generate_scene(1, config, models)
    assert np.array_equal(a.values, b.values) and np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.outcomes, b.outcomes)


def test_worker_pool_matches_in_process(datagen_config, tmp_path):
    single = run_datagen(datagen_config(tmp_path / "one", grasps=6))
    pooled = run_datagen(datagen_config(tmp_path / "two", grasps=12, workers=2))
    assert pooled["workers"] == 2 and pooled["grasps"] == 12
    one = read_shard(shard_paths(tmp_path / "one")[0])
    two = {k: v for k, v in read_shard(shard_paths(tmp_path / "two")[0]).items()}
    i = int(np.flatnonzero(two["scene_id"] == 0)[0])
    mine = two["grasp_scene"] == i
    assert np.array_equal(one["grasp_label"], two["grasp_label"][mine]) and single["grasps"] == 6
    assert np.array_equal(one["tsdf_values"][0], two["tsdf_values"][i])


def test_empty_object_set_is_an_input_error(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError):
        run_datagen(DatagenConfig(objects=str(empty), out=str(tmp_path / "out"), workers=1,
                                  progress=False))


def test_bad_config_is_rejected():
    with pytest.raises(ConfigError):
        DatagenConfig(scene="heap")
    with pytest.raises(ConfigError):
        DatagenConfig(views=(0, 3))
    with pytest.raises(ConfigError):
        DatagenConfig(grasps=0)


def test_numpy_tsdf_matches_the_kernel(box_world):
    world = box_world
    config = DatagenConfig(views=(3, 3))
    views = sample_views(np.random.default_rng(0), config, world.rest_positions)
    with DepthCamera(world.model, CAMERA, config.intrinsics) as camera:
        kernel = fuse_views(world, camera, views, config.intrinsics, "warp")
        plain = fuse_views(world, camera, views, config.intrinsics, "numpy")
    assert np.array_equal(kernel.weights, plain.weights) and kernel.weights.any()
    assert np.allclose(kernel.values, plain.values, atol=1e-5)
    (pk, nk), (pn, nn) = kernel.surface_points(), plain.surface_points()
    assert len(pk) > 100 and np.allclose(pk, pn, atol=1e-6) and np.allclose(nk, nn, atol=1e-5)
    # The box (5 x 3 x 8 cm at x = 0.5, y = 0) is where the surface is: its top face is at 8 cm.
    top = pk[(np.abs(nk[:, 2] - 1) < 0.1)]
    assert np.median(top[:, 2]) == pytest.approx(0.08, abs=0.004)


def test_the_numpy_tsdf_needs_no_warp():
    # The device machine has no Warp: datagen --tsdf numpy must import and fuse without it.
    code = ("import sys; sys.modules['warp'] = None\n"
            "import numpy as np\n"
            "from nbv_mj.geometry import Intrinsics\n"
            "from nbv_mj.training.rig import new_tsdf\n"
            "tsdf = new_tsdf('numpy')\n"
            "tsdf.integrate(np.full((480, 640), 0.5, np.float32), Intrinsics(), np.eye(4))\n"
            "assert tsdf.weights.any()\n")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_a_changed_parameter_is_refused_and_the_manifest_counts_the_data(box_set, datagen_config, tmp_path):
    out = tmp_path / "data"
    config = datagen_config(out, grasps=6)
    first = run_datagen(config)
    counts = read_manifest(out)["counts"]
    labels = np.concatenate([read_shard(p)["grasp_label"] for p in shard_paths(out)])
    assert counts == {"scenes": 1, "grasps": len(labels), "positives": int(labels.sum())}
    assert counts["grasps"] == first["grasps"]
    with pytest.raises(InputError, match="path_share"):
        run_datagen(replace(config, path_share=0.9))  # refused: another data parameter, same folder
    assert run_datagen(config)["scenes_done_before"] == 1
    [row, total] = dataset_counts([out])
    assert row["objects"] == str(box_set) and row["grasps"] == total["grasps"] == counts["grasps"]
    shown = CliRunner().invoke(app, ["data", str(out)])
    assert shown.exit_code == 0 and f"| {box_set} | packed | 1 | 1 | {counts['grasps']:,} |" in shown.output
    missing = CliRunner().invoke(app, ["data", str(tmp_path / "none")])
    assert missing.exit_code != 0 and "has no manifest.json" in missing.output


def test_policy_like_view_paths_look_at_an_object(box_set):
    config = DatagenConfig(views=(5, 5), path_share=1.0, path_top_share=0.0)
    centre = np.array([0.5, 0.0, 0.04])
    poses = sample_views(np.random.default_rng(3), config, centre[None])
    assert poses.shape == (5, 4, 4)
    offsets = poses[:, :3, 3] - centre
    radius = np.linalg.norm(offsets, axis=1)
    assert np.allclose(radius, radius[0]) and config.path_distance[0] <= radius[0] <= config.path_distance[1]
    polar = np.degrees(np.arccos(offsets[:, 2] / radius))
    assert np.allclose(polar, polar[0]) and 15.0 <= polar[0] <= 30.0
    azimuth = np.unwrap(np.arctan2(offsets[:, 1], offsets[:, 0]))
    steps = np.degrees(np.diff(azimuth))
    assert np.allclose(steps, steps[0]) and 5.0 <= abs(steps[0]) <= 30.0  # one short arc
    for T in poses:  # each view looks at the object: its optical axis points at the centre
        to_centre = (centre - T[:3, 3]) / np.linalg.norm(centre - T[:3, 3])
        assert np.allclose(T[:3, 2], to_centre)
    top = sample_views(np.random.default_rng(3), replace(config, path_top_share=1.0), centre[None])
    assert np.allclose(top[0][:3, 2], [0.0, 0.0, -1.0])  # a top start looks straight down
    scattered = sample_views(np.random.default_rng(3), replace(config, path_share=0.0), centre[None])
    for T in scattered:
        to_centre = (WORKSPACE.centre - T[:3, 3]) / np.linalg.norm(WORKSPACE.centre - T[:3, 3])
        assert np.allclose(T[:3, 2], to_centre)
