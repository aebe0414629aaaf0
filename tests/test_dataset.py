"""Grasp shards, balancing, input mappings and augmentation consistency."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from nbv_mj.errors import InputError
from nbv_mj.training.dataset import (
    AugmentConfig,
    GraspDataset,
    ShardWriter,
    augment_scenes,
    load_shards,
    read_manifest,
    read_shard,
    shard_paths,
)

G = 40
VS = 0.0075
PARAMS = {"voxel_size": VS, "scene": "packed", "views": [1, 6], "seed": 3}


def scene(rng, n_grasps: int, n_pos: int):
    values = rng.uniform(-1, 1, (G, G, G)).astype(np.float32)
    weights = (rng.random((G, G, G)) > 0.3).astype(np.float32)
    values[weights == 0] = 0
    pos = rng.uniform(0.01, 0.29, (n_grasps, 3)).astype(np.float32)
    quat = Rotation.random(n_grasps, random_state=rng).as_quat().astype(np.float32)
    width = rng.uniform(0.01, 0.08, n_grasps).astype(np.float32)
    label = np.r_[np.ones(n_pos), np.zeros(n_grasps - n_pos)].astype(np.uint8)
    return values, weights, pos, quat, width, label


def write(path, scenes, params=PARAMS, per_shard=2, first_id=0):
    with ShardWriter(path, params, scenes_per_shard=per_shard) as w:
        for i, s in enumerate(scenes):
            w.add_scene(first_id + i, *s)
    return w


def test_shard_round_trip_and_resume(tmp_path):
    rng = np.random.default_rng(0)
    scenes = [scene(rng, n, n // 2) for n in (5, 0, 7, 3, 4)]
    write(tmp_path, scenes)
    paths = shard_paths(tmp_path)
    assert [p.name for p in paths] == ["shard_000000.npz", "shard_000001.npz", "shard_000002.npz"]
    assert read_manifest(tmp_path)["params"] == json.loads(json.dumps(PARAMS))
    data = [read_shard(p) for p in paths]
    assert np.concatenate([d["scene_id"] for d in data]).tolist() == [0, 1, 2, 3, 4]
    d0 = data[0]
    np.testing.assert_allclose(d0["tsdf_values"][0], scenes[0][0], atol=1e-3)  # float16
    np.testing.assert_array_equal(d0["tsdf_observed"][0], scenes[0][1] > 0)
    first = d0["grasp_scene"] == 0
    for key, k in (("grasp_position", 2), ("grasp_quaternion", 3), ("grasp_width", 4), ("grasp_label", 5)):
        np.testing.assert_array_equal(d0[key][first], scenes[0][k])
    assert not list(tmp_path.glob("*.tmp"))

    # Resume with the same params: numbering continues, done ids are known, duplicates refused.
    w = ShardWriter(tmp_path, dict(PARAMS), scenes_per_shard=2)
    assert w.done_scene_ids == {0, 1, 2, 3, 4}
    with pytest.raises(InputError, match="already stored"):
        w.add_scene(3, *scenes[0])
    w.add_scene(9, *scenes[0])
    w.close()
    assert shard_paths(tmp_path)[-1].name == "shard_000003.npz"

    with pytest.raises(InputError, match=r"different parameters.*seed"):
        ShardWriter(tmp_path, dict(PARAMS, seed=4))


def test_writer_rejects_bad_scenes(tmp_path):
    rng = np.random.default_rng(1)
    values, weights, pos, quat, width, label = scene(rng, 3, 1)
    with ShardWriter(tmp_path, PARAMS) as w:
        with pytest.raises(InputError, match="TSDF must be"):
            w.add_scene(0, values[:20], weights, pos, quat, width, label)
        with pytest.raises(InputError, match="NaN"):
            w.add_scene(0, np.full_like(values, np.nan), weights, pos, quat, width, label)
        with pytest.raises(InputError, match="unit"):
            w.add_scene(0, values, weights, pos, quat * 2, width, label)
        with pytest.raises(InputError, match="0 or 1"):
            w.add_scene(0, values, weights, pos, quat, width, label + 2)
    with pytest.raises(InputError, match="voxel_size"):
        ShardWriter(tmp_path / "other", {"scene": "pile"})


def test_reading_directories_without_data_fails_clearly(tmp_path):
    with pytest.raises(InputError, match="no manifest.json"):
        GraspDataset(tmp_path)
    ShardWriter(tmp_path / "empty", PARAMS).close()
    with pytest.raises(InputError, match="no shards"):
        GraspDataset(tmp_path / "empty")
    with pytest.raises(InputError, match="no dataset directories"):
        GraspDataset([])


def test_balancing(tmp_path):
    rng = np.random.default_rng(2)
    write(tmp_path / "a", [scene(rng, 40, 10) for _ in range(6)])
    write(tmp_path / "b", [scene(rng, 40, 10) for _ in range(4)])
    dirs = [tmp_path / "a", tmp_path / "b"]
    full = GraspDataset(dirs)
    r = full.report
    assert (r.positives_before, r.negatives_before) == (100, 300)
    assert (r.positives, r.negatives) == (100, 100) and r.scenes == 10
    assert "100 pos / 100 neg" in str(r)
    unbalanced = GraspDataset(dirs, balance=False)
    assert (unbalanced.report.positives, unbalanced.report.negatives) == (100, 300)
    assert sum(len(unbalanced[i]["label"]) for i in range(len(unbalanced))) == 400
    shared = load_shards(dirs)  # one load, several datasets
    assert GraspDataset(shared, seed=0)._scenes.tolist() == full._scenes.tolist()

    item = full[0]
    assert item["input"].shape == (1, G, G, G) and item["input"].dtype == torch.float32
    assert float(item["input"].min()) >= 0 and float(item["input"].max()) <= 1
    batches = list(full.batches(4, shuffle=False))
    assert [len(b["input"]) for b in batches] == [4, 4, 2]
    b0 = batches[0]
    assert b0["input"].shape == (4, 1, G, G, G) and b0["index"].shape[1] == 4
    n0 = len(full[0]["label"])
    assert (b0["index"][:n0, 0] == 0).all() and (b0["index"][n0:, 0] > 0).all()
    torch.testing.assert_close(b0["input"][1], full[1]["input"])
    torch.testing.assert_close(b0["index"][:n0, 1:], full[0]["index"])
    assert sum(len(b["label"]) for b in batches) == 200

    write(tmp_path / "pos", [scene(rng, 5, 5)])
    with pytest.raises(InputError, match="cannot balance"):
        GraspDataset(tmp_path / "pos")


def blob_scene():
    """An L-shaped block (no rotational symmetry) with a grasp on its short arm."""
    grid = torch.zeros(1, G, G, G)
    grid[0, 10:30, 12:16, 0:8] = 0.25  # long arm along x
    grid[0, 10:14, 16:26, 0:8] = 0.75  # short arm along y at the x = 10 end
    voxel = np.array([11, 22, 5])
    pos = torch.tensor((voxel + 0.5)[None], dtype=torch.float32)
    quat = torch.tensor(Rotation.from_euler("xyz", [180, 0, 20], degrees=True).as_quat()[None], dtype=torch.float32)
    return grid, voxel, pos, quat


def transform(grid, pos, quat, degrees, shift=(0, 0, 0)):
    return augment_scenes(grid, pos, quat, torch.zeros(1, dtype=torch.long),
                          torch.tensor([np.deg2rad(degrees)], dtype=torch.float64), torch.tensor([shift]))


def test_quarter_turn_moves_grid_and_grasp_consistently():
    grid, voxel, pos, quat = blob_scene()
    g2, p2, q2 = transform(grid, pos, quat, 90)
    np.testing.assert_array_equal(g2[0].numpy(), np.rot90(grid[0].numpy(), 1, axes=(0, 1)))
    new_voxel = np.floor(p2[0].numpy()).astype(int)
    np.testing.assert_array_equal(new_voxel, [G - 1 - voxel[1], voxel[0], voxel[2]])  # (x, y) -> (-y, x)
    assert g2[0][tuple(new_voxel)] == grid[0][tuple(voxel)] == 0.75
    R, R2 = Rotation.from_quat(quat[0].numpy()).as_matrix(), Rotation.from_quat(q2[0].numpy()).as_matrix()
    Rz = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(R2, Rz @ R, atol=1e-6)
    # The closing axis (x) turned by +90 degrees about z; the approach (z) is unchanged.
    np.testing.assert_allclose(R2[:, 0], Rz @ R[:, 0], atol=1e-6)
    np.testing.assert_allclose(R2[:, 2], R[:, 2], atol=1e-6)


def test_arbitrary_rotation_and_shift_keep_grasp_on_its_feature():
    grid, voxel, pos, quat = blob_scene()
    g2, p2, q2 = transform(grid, pos, quat, 37.0, shift=(2, -3, 1))
    new_voxel = np.floor(p2[0].numpy()).astype(int)
    assert g2[0][tuple(new_voxel)] == 0.75
    assert np.isclose(int((g2 == 0.75).sum()), int((grid == 0.75).sum()), rtol=0.2)  # nearest resampling
    assert g2[0, :, :, 0].sum() == 0  # shifted up by one voxel: the floor layer is empty
    turn = Rotation.from_quat(q2[0].numpy()) * Rotation.from_quat(quat[0].numpy()).inv()
    np.testing.assert_allclose(turn.as_rotvec(), [0, 0, np.deg2rad(37.0)], atol=1e-6)
    # The same scene twice in one batch with different transforms: each gets its own.
    g3, p3, _ = augment_scenes(grid.repeat(2, 1, 1, 1), pos.repeat(2, 1), quat.repeat(2, 1), torch.tensor([0, 1]),
                               torch.tensor([0.0, np.pi / 2], dtype=torch.float64), torch.zeros(2, 3))
    torch.testing.assert_close(g3[0], grid[0])
    torch.testing.assert_close(g3[1], transform(grid, pos, quat, 90)[0][0])
    torch.testing.assert_close(p3[0], pos[0])


def test_dataset_augmentation_moves_labels_with_the_grid(tmp_path):
    """Each grasp's voxel carries a unique TSDF value; augmentation must carry it along, and the
    grasps' orientations must turn by the same rotation as their positions."""
    rng = np.random.default_rng(3)
    values = np.zeros((G, G, G), np.float32)
    voxels = np.unique(rng.integers(8, 32, (12, 3)), axis=0)  # stays inside the grid after a 3-voxel shift
    n = len(voxels)
    tags = np.linspace(-0.9, 0.9, n).astype(np.float16).astype(np.float32)
    values[tuple(voxels.T)] = tags
    quat = Rotation.random(n, random_state=1).as_quat()
    labels = np.arange(n) % 2
    write(tmp_path, [(values, np.ones_like(values), (voxels + 0.5) * VS, quat, np.full(n, 0.04), labels)])
    ds = GraspDataset(tmp_path, balance=False, augment=AugmentConfig(quarter_turns_only=True, max_shift_xy=3))
    torch.manual_seed(0)
    angles = set()
    for _ in range(10):
        item = ds[0]
        assert len(item["label"]) == n
        under_grasps = item["input"][0][tuple(item["index"].T)].numpy()
        np.testing.assert_array_equal(under_grasps, np.float16(0.5 * (tags + 1)))  # inputs kept as float16
        rel = Rotation.from_quat(item["quaternion"].numpy()) * Rotation.from_quat(quat).inv()
        Rs = rel.as_matrix()
        np.testing.assert_allclose(Rs, Rs[:1].repeat(n, 0), atol=1e-5)  # one rotation for all grasps
        Rz = Rs[0]
        assert Rz[2, 2] == pytest.approx(1.0)  # about z
        c = np.array([G / 2, G / 2, 0])
        offset = (item["index"].numpy() + 0.5 - c) - (voxels + 0.5 - c) @ Rz.T
        np.testing.assert_allclose(offset, offset[:1].repeat(n, 0), atol=1e-5)  # same rigid motion
        angles.add(round(float(np.degrees(rel[0].magnitude()))))
        np.testing.assert_allclose(item["width"].numpy(), 0.04 / VS, rtol=1e-5)  # voxel units
    assert len(angles) > 1


def test_shards_load_as_either_input_mapping(tmp_path):
    rng = np.random.default_rng(4)
    values, weights, *rest = scene(rng, 10, 3)
    values[0, 0, :3] = [1.0, 0.5, -0.99]
    weights[0, 0, :3] = 1.0
    write(tmp_path / "a", [(values, weights, *rest)])
    observed = load_shards(tmp_path / "a").inputs[0].float()
    band = load_shards(tmp_path / "a", "narrow_band").inputs[0].float()
    # float16 storage: compare with the mapping of the stored values
    stored = values.astype(np.float16).astype(np.float32)
    inside = (weights > 0) & (stored >= -0.98) & (stored < 0.98)
    torch.testing.assert_close(band.numpy(), np.where(inside, 0.5 * (stored + 1), 0).astype(np.float32),
                               atol=1e-3, rtol=0)
    assert float(observed[0, 0, 0]) == 1.0 and float(band[0, 0, 0]) == 0.0  # free space
    assert float(band[0, 0, 1]) == pytest.approx(0.75, abs=1e-3)
    assert float(observed[0, 0, 2]) > 0 and float(band[0, 0, 2]) == 0.0  # beyond the band
    with pytest.raises(InputError, match="input mapping"):
        load_shards(tmp_path / "a", "raw")
