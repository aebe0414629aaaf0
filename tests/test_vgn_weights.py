"""Checkpoint conventions and the import of VGN's own weights (``nbv-mj import-vgn``)."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy import ndimage
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, make_pose
from nbv_mj.grasping import checkpoint as ckpt
from nbv_mj.grasping.conventions import AUTHORS_VGN, OURS, Conventions
from nbv_mj.grasping.detection import VGN, detect_grasps
from nbv_mj.grasping.postprocess import DetectionConfig, front_surface_mask, surface_mask
from nbv_mj.grasping.network import VGNNet, tsdf_to_network_input
from nbv_mj.grasping.vgn_weights import KEYS, import_vgn
from nbv_mj.paths import file_sha256
from nbv_mj.robot import panda
from nbv_mj.workspace import WORKSPACE

G, VS = 40, 0.0075
AUTHORS_FILE = Path(__file__).resolve().parents[2] / "shared" / "weights" / "vgn" / "vgn_conv.pth"
# VGN's grasp point: the hand frame's centre of mass (0.04 m) plus its T_ee_com (0.025 m).
VGN_GRASP_DEPTH = 0.065


def test_the_authors_tcp_offset_is_our_tcp_less_their_grasp_depth():
    assert AUTHORS_VGN.tcp_offset == pytest.approx(panda.TCP_OFFSET - VGN_GRASP_DEPTH, abs=1e-12)


@pytest.mark.parametrize("yaw, tilt", [(0.0, 0.0), (0.7, 0.4), (-2.0, 1.1)])
def test_a_vgn_grasp_decodes_to_the_tcp_pose_of_ours(yaw, tilt):
    # One hand pose, written in both conventions: ours predicts the TCP (closing along x), VGN
    # the hand's own frame (closing along y) at the finger base, on a voxel corner.
    R_hand = Rotation.from_euler("zx", [yaw, np.pi - tilt]).as_matrix()
    base = np.array([12, 20, 9]) * VS  # VGN's grasp point on voxel (12, 20, 9)'s corner
    T_hand = make_pose(R_hand, base - VGN_GRASP_DEPTH * R_hand[:, 2])
    T_tcp = T_hand @ panda.T_HAND_TCP

    T_vgn = AUTHORS_VGN.tcp_poses(np.array([[12, 20, 9]]), Rotation.from_matrix(R_hand).as_quat()[None], VS)[0]
    np.testing.assert_allclose(T_vgn, T_tcp, atol=1e-12)
    # The same TCP in our convention: its own rotation, at the centre of the voxel holding it.
    ours_voxel = np.floor(T_tcp[:3, 3] / VS).astype(int)
    q_tcp = Rotation.from_matrix(T_tcp[:3, :3]).as_quat()[None]
    T_ours = OURS.tcp_poses(ours_voxel[None], q_tcp, VS)[0]
    np.testing.assert_allclose(T_ours[:3, :3], T_tcp[:3, :3], atol=1e-12)
    assert np.abs(T_ours[:3, 3] - T_tcp[:3, 3]).max() <= VS / 2 + 1e-12
    # A label at that TCP is scored at VGN's voxel (the finger base, rounded), and at ours.
    label = T_tcp[:3, 3][None].astype(np.float32)
    assert np.floor(AUTHORS_VGN.label_positions(label, q_tcp, VS)).astype(int).tolist() == [[12, 20, 9]]
    assert np.floor(OURS.label_positions(label, q_tcp, VS)).astype(int).tolist() == [ours_voxel.tolist()]


def test_our_label_positions_are_the_tcp_in_voxels_exactly():
    positions = np.random.default_rng(0).uniform(0, 0.3, (50, 3)).astype(np.float32)
    quats = Rotation.random(50, random_state=1).as_quat().astype(np.float32)
    got = OURS.label_positions(positions, quats, VS)
    assert got.dtype == np.float32 and np.array_equal(got, positions / VS)


def _ball_tsdf(centre=(20, 20, 12), radius=8.0, trunc=4.0):
    """Analytic TSDF (voxel units) of a ball, unobserved deeper than the truncation."""
    sd = np.linalg.norm(np.indices((G, G, G)).transpose(1, 2, 3, 0) + 0.5 - np.asarray(centre), axis=-1) - radius
    weights = (sd >= -trunc).astype(np.float32)
    return np.where(weights > 0, np.clip(sd / trunc, -1, 1), 0).astype(np.float32), weights


def test_vgn_mask_is_its_dilation_of_the_front_band():
    values, weights = _ball_tsdf()
    grid = tsdf_to_network_input(values, weights, "narrow_band")
    expected = ndimage.binary_dilation(grid > 0.5, iterations=2, mask=~((grid > 1e-3) & (grid < 0.5)))
    got = front_surface_mask(torch.from_numpy(values), torch.from_numpy(weights)).numpy()
    assert np.array_equal(got, expected)
    column = got[20, 20]  # the top is at z = 20: VGN keeps free space, never the inside
    assert column[20:26].all() and not column[4:20].any()  # (below z = 4: free space under the ball)
    ours = surface_mask(torch.from_numpy(values), torch.from_numpy(weights), DetectionConfig()).numpy()
    assert ours[20, 20, 17] and not got[20, 20, 17]
    assert np.array_equal(surface_mask(torch.from_numpy(values), torch.from_numpy(weights), DetectionConfig(),
                                       AUTHORS_VGN).numpy(), expected)


def _vgn_state_dict(net: VGNNet) -> dict[str, torch.Tensor]:
    ours = net.state_dict()
    return {vgn: ours[key].clone() for vgn, key in KEYS.items()}


def test_import_of_a_synthetic_state_dict(tmp_path):
    torch.manual_seed(0)
    source_net = VGNNet()
    with torch.no_grad():
        source_net.heads.width.bias.fill_(4.0)  # positive widths (voxels), which detection accepts
    src = tmp_path / "vgn_conv.pth"
    torch.save(_vgn_state_dict(source_net), src)
    out = import_vgn(src, tmp_path / "ckpt" / "authors.pt")
    net, metadata, conventions = ckpt.read_checkpoint(out)
    assert conventions == AUTHORS_VGN and net.input_mapping == "narrow_band"
    assert metadata["imported"]["sha256"] == file_sha256(src)
    assert metadata["imported"]["parameters"] == 313_238
    x = torch.rand(1, 1, G, G, G)
    with torch.no_grad():
        for a, b in zip(source_net(x), net(x)):
            torch.testing.assert_close(a, b, atol=0, rtol=0)
    vgn = VGN(out)
    assert vgn.conventions == AUTHORS_VGN
    # Detection decodes with the checkpoint's conventions, on the dense path and the fast one alike.
    values, weights = _ball_tsdf()
    T_base_task = make_pose(np.eye(3), WORKSPACE.lower)
    config = DetectionConfig(threshold=0.0, max_width=None, min_width=0.0, max_grasps=30)
    fast = vgn.detect(values, weights, T_base_task, VS, config)
    dense = detect_grasps(vgn.predict(values, weights, VS), values, weights, T_base_task, VS, config, AUTHORS_VGN)
    assert fast and [g.voxel for g in fast] == [g.voxel for g in dense]
    for f, d in zip(fast, dense):
        np.testing.assert_allclose(f.T_base_tcp, d.T_base_tcp, atol=1e-5)
    front = front_surface_mask(torch.from_numpy(values), torch.from_numpy(weights)).numpy()
    assert all(front[g.voxel] for g in fast)
    q = vgn.predict(values, weights, VS).rotation[(slice(None), *fast[0].voxel)]
    expected = AUTHORS_VGN.tcp_poses(np.array([fast[0].voxel]), (q / np.linalg.norm(q))[None], VS)[0]
    np.testing.assert_allclose(fast[0].T_task_tcp, expected, atol=1e-5)


def test_import_errors_name_the_input(tmp_path):
    good = _vgn_state_dict(VGNNet())

    def saved(name: str, payload) -> Path:
        torch.save(payload, tmp_path / name)
        return tmp_path / name

    cases = [
        (saved("list.pth", [torch.zeros(1)]), "not a state dict"),
        (saved("missing.pth", {k: v for k, v in good.items() if k != "conv_width.bias"}),
         "missing conv_width.bias"),
        (saved("extra.pth", {**good, "conv_depth.weight": torch.zeros(1)}), "unexpected conv_depth.weight"),
        (saved("shape.pth", {**good, "conv_rot.weight": torch.zeros(3, 16, 5, 5, 5)}),
         r"conv_rot.weight \(3, 16, 5, 5, 5\) \(expected \(4, 16, 5, 5, 5\)\)"),
        (ckpt.save_checkpoint(tmp_path / "ours.pt", VGNNet()), "already an nbv_mj checkpoint"),
        (tmp_path / "absent.pth", "is not a file"),
    ]
    (tmp_path / "garbage.pth").write_bytes(b"not a pickle at all")
    cases.append((tmp_path / "garbage.pth", "cannot be read as a torch file"))
    runner = CliRunner()
    for src, message in cases:
        with pytest.raises(InputError, match=message):
            import_vgn(src, tmp_path / "out.pt")
        result = runner.invoke(app, ["import-vgn", str(src), "--out", str(tmp_path / "out.pt")])
        assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1, result.output
    assert not (tmp_path / "out.pt").exists()  # nothing written for a bad source
    with pytest.raises(InputError, match="is a folder"):
        import_vgn(saved("fine.pth", good), tmp_path)


def test_conventions_are_recorded_and_checked(tmp_path, untrained_net):
    shipped = ckpt.read_checkpoint().conventions  # ours, with the quality referred to v3's prior
    assert shipped.quality_logit_offset > 0 and dataclasses.replace(shipped, quality_logit_offset=0.0) == OURS
    legacy = torch.load(ckpt.save_checkpoint(tmp_path / "legacy.pt", untrained_net), weights_only=True)
    legacy["version"] = 1  # a version-1 file carries no conventions record and reads as ours
    del legacy["conventions"]
    torch.save(legacy, tmp_path / "legacy.pt")
    assert ckpt.read_checkpoint(tmp_path / "legacy.pt").conventions == OURS
    band = ckpt.save_checkpoint(tmp_path / "band.pt", VGNNet("narrow_band"))
    assert ckpt.read_checkpoint(band).conventions == Conventions(input_mapping="narrow_band")
    with pytest.raises(InputError, match="input mapping"):
        ckpt.save_checkpoint(tmp_path / "x.pt", untrained_net, conventions=AUTHORS_VGN)
    good = ckpt.save_checkpoint(tmp_path / "a.pt", VGNNet("narrow_band"), conventions=AUTHORS_VGN)
    assert ckpt.read_checkpoint(good).conventions == AUTHORS_VGN

    def variant(**conventions) -> Path:
        payload = torch.load(good, weights_only=True)
        payload["conventions"] = {**payload["conventions"], **conventions}
        torch.save(payload, tmp_path / "v.pt")
        return tmp_path / "v.pt"

    with pytest.raises(InputError, match="mask 'sideways'"):
        ckpt.read_checkpoint(variant(mask="sideways"))
    with pytest.raises(InputError, match="quaternion_order 'wxyz'"):
        ckpt.read_checkpoint(variant(quaternion_order="wxyz"))
    with pytest.raises(InputError, match=r"disagree on \['input_mapping'\]"):
        ckpt.read_checkpoint(variant(input_mapping="observed"))
    with pytest.raises(InputError, match="needs the fields"):
        ckpt.read_checkpoint(variant(depth=1.0))
    older = torch.load(good, weights_only=True)  # a record written before quality_logit_offset existed
    del older["conventions"]["quality_logit_offset"]
    torch.save(older, tmp_path / "older.pt")
    assert ckpt.read_checkpoint(tmp_path / "older.pt").conventions == AUTHORS_VGN
    with pytest.raises(InputError, match="quality_logit_offset must be a finite number"):
        ckpt.read_checkpoint(variant(quality_logit_offset=float("nan")))
    payload = torch.load(good, weights_only=True)
    del payload["conventions"]
    torch.save(payload, tmp_path / "none.pt")
    with pytest.raises(InputError, match="conventions record"):
        ckpt.read_checkpoint(tmp_path / "none.pt")


@pytest.mark.skipif(not AUTHORS_FILE.is_file(), reason="the authors' weights (../shared/weights/vgn) are absent")
def test_the_authors_weights_import_and_grasp_a_rendered_scene(tmp_path):
    from nbv_mj.sim.camera import DepthCamera
    from nbv_mj.sim.object_sets import load_object_set
    from nbv_mj.sim.scenes.generate import SceneConfig, generate_packed
    from nbv_mj.training.clutter import ClutterConfig, clutter_views
    from nbv_mj.training.grasp_trial import GraspWorld, TrialConfig
    from nbv_mj.training.rig import CAMERA, camera_hook, fuse_views

    torch.set_num_threads(1)
    out = import_vgn(AUTHORS_FILE, tmp_path / "authors.pt")
    vgn = VGN(out)
    assert vgn.metadata["imported"]["sha256"] == file_sha256(AUTHORS_FILE)
    models = load_object_set("test")
    by_name = {m.name: m for m in models}
    intr = Intrinsics()
    T_base_task = make_pose(np.eye(3), WORKSPACE.lower)
    found, raw_near = 0, []

    def near_surface(p: np.ndarray) -> bool:  # an observed voxel at or behind a surface within 2 voxels
        i, j, k = np.floor(p / tsdf.voxel_size).astype(int)
        box = tuple(slice(max(a - 2, 0), a + 3) for a in (i, j, k))
        return bool(((tsdf.weights[box] > 0) & (tsdf.values[box] <= 0)).any())

    for seed in range(3):
        scene = generate_packed(models, 1000 + seed, "test", SceneConfig(min_objects=2, max_objects=2))
        world = GraspWorld(scene, by_name, TrialConfig(), intr, extra_hooks=(camera_hook(intr),))
        with DepthCamera(world.model, CAMERA, intr) as camera:
            tsdf = fuse_views(world, camera, clutter_views(ClutterConfig()), intr)
        grasps = vgn.detect(tsdf.values, tsdf.weights, T_base_task, tsdf.voxel_size)
        found += bool(grasps)
        for g in grasps:
            # VGN scores the finger base, in free space; decoded, the TCP reaches the object.
            p, approach = g.T_task_tcp[:3, 3], g.T_task_tcp[:3, 2]
            assert near_surface(p), (seed, g.voxel)
            raw_near.append(near_surface(p - AUTHORS_VGN.tcp_offset * approach))
    assert found >= 2, f"the authors' weights found grasps in only {found} of 3 rendered scenes"
    assert np.mean(raw_near) < 0.5  # without the offset most grasp points hang in the air


def test_fine_tuning_the_authors_weights_warns_that_ours_take_over(tmp_path):
    from nbv_mj.training.train import TrainConfig, initial_network

    src = tmp_path / "vgn_conv.pth"
    torch.save(_vgn_state_dict(VGNNet()), src)
    authors = import_vgn(src, tmp_path / "authors.pt")
    with pytest.warns(UserWarning, match="other conventions than ours"):
        net = initial_network(TrainConfig(init_checkpoint=str(authors), input_mapping="narrow_band"),
                              torch.device("cpu"))
    assert net.input_mapping == "narrow_band"
    ours = ckpt.save_checkpoint(tmp_path / "ours.pt", VGNNet("narrow_band"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        initial_network(TrainConfig(init_checkpoint=str(ours), input_mapping="narrow_band"), torch.device("cpu"))
