"""Rendered depth and segmentation agree with the reported camera pose and intrinsics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, look_at, transform_points
from nbv_mj.robot import panda
from nbv_mj.sim import world
from nbv_mj.sim.camera import DepthCamera, free_camera_hook

BOX_CENTRE = np.array([0.5, 0.02, 0.06])
BOX_HALF = np.array([0.04, 0.03, 0.06])
BOX_YAW = 0.4


def _box_rotation() -> np.ndarray:
    c, s = np.cos(BOX_YAW), np.sin(BOX_YAW)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def add_box(spec: mujoco.MjSpec) -> None:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, _box_rotation().ravel())
    body = spec.worldbody.add_body(name="box", pos=BOX_CENTRE - [0.0, 0.0, 1e-4], quat=quat)
    body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX_HALF, rgba=[0.1, 0.8, 0.2, 1.0])


def add_probe_camera(spec: mujoco.MjSpec, T_world_cam: np.ndarray) -> None:
    """A world camera at an optical-frame pose (MuJoCo cameras look along -z, y up)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (T_world_cam[:3, :3] @ np.diag([1.0, -1.0, -1.0])).ravel())
    spec.worldbody.add_camera(name="probe", pos=T_world_cam[:3, 3], quat=quat)


def box_distance(points: np.ndarray) -> np.ndarray:
    """Unsigned distance of world points to the box surface."""
    local = (points - (BOX_CENTRE - [0.0, 0.0, 1e-4])) @ _box_rotation()
    q = np.abs(local) - BOX_HALF
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return np.abs(outside + inside)


def check_depth_on_surfaces(model, data, cam: DepthCamera) -> None:
    depth, seg = cam.render_depth(data), cam.render_segmentation(data)
    intr = cam.intrinsics
    assert depth.dtype == np.float32 and depth.shape == (intr.height, intr.width)
    assert seg.dtype == np.int32 and seg.shape == depth.shape
    points = transform_points(cam.T_world_cam(data), intr.backproject(depth))
    box = seg == model.body("box").id
    table = seg == model.body(world.TABLE_BODY).id
    assert box.sum() > 500 and table.sum() > 1000
    assert np.all(depth[box | table] > 0)
    assert box_distance(points[box]).max() <= 2e-3
    assert np.abs(points[table][:, 2]).max() <= 2e-3
    # Intrinsics reported == rendered: casting our own pinhole rays (K, T_world_cam) at the box
    # reproduces the rendered silhouette up to the pixels its outline passes through.
    hit = analytic_box_hits(intr, cam.T_world_cam(data))
    edge = ndimage.binary_dilation(hit) & ~ndimage.binary_erosion(hit)
    assert not np.any((hit ^ box) & ~edge)
    assert (hit ^ box).sum() <= 0.5 * edge.sum()


def analytic_box_hits(intr: Intrinsics, T_world_cam: np.ndarray) -> np.ndarray:
    """(H, W) mask of the pixels whose ray through the pixel centre hits the box (slab test)."""
    v, u = np.indices((intr.height, intr.width), dtype=np.float64)
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    R_box = _box_rotation()
    origin = (T_world_cam[:3, 3] - (BOX_CENTRE - [0.0, 0.0, 1e-4])) @ R_box
    direction = rays @ T_world_cam[:3, :3].T @ R_box
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-BOX_HALF - origin) / direction, (BOX_HALF - origin) / direction
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return (t_near <= t_far) & (t_far > 0)


@pytest.fixture(scope="module")
def arm_world():
    return world.build_world(objects=[add_box])


def test_wrist_camera_default_intrinsics(arm_world):
    model, data = arm_world
    with DepthCamera(model) as cam:
        assert cam.intrinsics == Intrinsics()
        check_depth_on_surfaces(model, data, cam)
        # The optical frame rides on the hand exactly as panda.T_HAND_CAM says.
        hand = data.body(panda.HAND_BODY)
        T_world_hand = np.eye(4)
        T_world_hand[:3, :3], T_world_hand[:3, 3] = hand.xmat.reshape(3, 3), hand.xpos
        np.testing.assert_allclose(cam.T_world_cam(data), T_world_hand @ panda.T_HAND_CAM, atol=1e-9)
        # From HOME the camera sees the workspace centre and no part of the robot.
        seg = cam.render_segmentation(data)
        robot = {model.body(b).id for b in (*panda.LINK_BODIES, panda.HAND_BODY, *panda.FINGER_BODIES)}
        assert not np.isin(seg, list(robot)).any()


def test_images_match_a_full_quality_renderer_and_the_model_keeps_its_settings(arm_world):
    # DepthCamera makes its context without a shadow map or multisampling; a default
    # mujoco.Renderer (both on, 10,000 scene geoms) gives the same depth and segmentation.
    model, data = arm_world
    quality = model.vis.quality.shadowsize, model.vis.quality.offsamples
    with DepthCamera(model) as cam:
        assert (model.vis.quality.shadowsize, model.vis.quality.offsamples) == quality != (0, 0)
        depth, seg = cam.render_depth(data), cam.render_segmentation(data)
        cam._renderer.close()
        cam._renderer = mujoco.Renderer(model, cam.intrinsics.height, cam.intrinsics.width)
        np.testing.assert_array_equal(cam.render_depth(data), depth)
        np.testing.assert_array_equal(cam.render_segmentation(data), seg)


@pytest.mark.parametrize("intrinsics", [
    Intrinsics(640, 480, 500.0, 560.0, 300.0, 260.0, 0.1, 1.5),  # fx != fy, off-centre
    Intrinsics(320, 240, 270.0, 270.0, 159.5, 119.5),  # the default, downsampled 2x
    Intrinsics(848, 480, 420.0, 421.0, 430.2, 236.7, 0.2, 3.0),  # D435-like, beyond 640 wide
])
def test_probe_camera_non_default_intrinsics(intrinsics):
    T = look_at([0.2, -0.3, 0.45], BOX_CENTRE)
    spec = world.world_spec(intrinsics, objects=[add_box, lambda s: add_probe_camera(s, T)])
    model, data = world.compile_world(spec)
    with DepthCamera(model, "probe", intrinsics) as cam:
        np.testing.assert_allclose(cam.T_world_cam(data), T, atol=1e-6)
        check_depth_on_surfaces(model, data, cam)
        # What MuJoCo stores is what we report (resolution, focal lengths, principal point).
        cid = cam.camera_id
        w, h = model.cam_resolution[cid]
        fx, fy, px, py = model.cam_intrinsic[cid] / np.tile(model.cam_sensorsize[cid], 2) * [w, h, w, h]
        assert (w, h) == (intrinsics.width, intrinsics.height)
        np.testing.assert_allclose([fx, fy, (w - 1) / 2 - px, (h - 1) / 2 - py],
                                   [intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy], rtol=1e-6)


def test_no_hit_and_far_clipping_give_zero():
    intrinsics = Intrinsics(160, 120, 135.0, 135.0, 79.5, 59.5, 0.05, 0.5)
    up = look_at([0.5, 0.0, 0.3], [0.5, 0.0, 2.0])
    far_view = look_at([0.5, 0.0, 1.0], BOX_CENTRE)  # the box top is 0.88 m away: beyond far
    # The free-hand world: no arm above the table (its hand floats 0.7 m from far_view).
    spec = world.free_hand_spec(intrinsics, objects=[add_box, lambda s: add_probe_camera(s, up)])
    model, data = world.compile_world(spec)
    with DepthCamera(model, "probe", intrinsics) as cam:
        assert np.all(cam.render_depth(data) == 0.0)
        assert np.all(cam.render_segmentation(data) == -1)
        cam.place(far_view)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(cam.T_world_cam(data), far_view, atol=1e-6)
        assert analytic_box_hits(intrinsics, far_view).sum() > 100  # in view, but beyond far
        assert np.all(cam.render_depth(data) == 0.0)


def test_a_free_camera_renders_from_where_it_is_placed_and_a_mounted_one_is_refused(arm_world):
    intrinsics = Intrinsics(320, 240, 270.0, 270.0, 159.5, 119.5)
    views = [look_at([0.2, -0.3, 0.45], BOX_CENTRE), look_at([0.8, 0.25, 0.5], BOX_CENTRE)]
    spec = world.world_spec(intrinsics, objects=[add_box, free_camera_hook("rig", intrinsics)])
    model, data = world.compile_world(spec)
    assert model.cam_bodyid[model.camera("rig").id] == 0  # on the world body
    with DepthCamera(model, "rig", intrinsics) as cam:
        for T in views:
            cam.place(T)
            mujoco.mj_forward(model, data)
            np.testing.assert_allclose(cam.T_world_cam(data), T, atol=1e-6)
            check_depth_on_surfaces(model, data, cam)
    arm_model, _ = arm_world
    with DepthCamera(arm_model) as wrist, pytest.raises(ValueError, match="mounted on a body"):
        wrist.place(views[0])


def test_helper_volumes_and_sites_are_not_rendered():
    # A camera inside the workspace cube looking at the table: the cube (a site) must not show.
    intrinsics = Intrinsics(160, 120, 135.0, 135.0, 79.5, 59.5)
    T = look_at([0.5, 0.0, 0.25], [0.5, 0.0, 0.0])
    model, data = world.compile_world(world.world_spec(intrinsics, objects=[lambda s: add_probe_camera(s, T)]))
    with DepthCamera(model, "probe", intrinsics) as cam:
        np.testing.assert_allclose(cam.render_depth(data), 0.25, atol=1e-4)


def test_bad_camera_inputs_raise(arm_world):
    model, _ = arm_world
    with pytest.raises(InputError, match="not in the model"):
        DepthCamera(model, "no_such_camera")
    with pytest.raises(InputError, match="Intrinsics"):
        DepthCamera(model, panda.CAMERA, (640, 480, 540.0))
    with pytest.raises(InputError, match="principal point"):
        Intrinsics(640, 480, 540.0, 540.0, 700.0, 240.0)
