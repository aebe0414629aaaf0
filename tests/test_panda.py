"""The Panda MJCF against Franka's published kinematics and limits, and the hand's grasp force."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.geometry import invert, make_pose, rotation_angle
from nbv_mj.robot import panda
from nbv_mj.sim import world


def dh_flange_pose(q: np.ndarray) -> np.ndarray:
    """T_base_flange from Franka's modified DH table (Craig): RotX(alpha) TransX(a) RotZ(q) TransZ(d)."""
    def link(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        return np.array([[ct, -st, 0.0, a],
                         [st * ca, ct * ca, -sa, -d * sa],
                         [st * sa, ct * sa, ca, d * ca],
                         [0.0, 0.0, 0.0, 1.0]])

    T = np.eye(4)
    for a, d, alpha, theta in zip(panda.DH_A, panda.DH_D, panda.DH_ALPHA, q):
        T = T @ link(a, d, alpha, theta)
    return T @ link(0.0, panda.FLANGE_D, 0.0, 0.0)


def site_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    s = model.site(name).id
    return make_pose(data.site_xmat[s].reshape(3, 3), data.site_xpos[s])


@pytest.fixture
def arm():
    """A fresh arm world at HOME (building it takes milliseconds)."""
    return world.build_world()


def test_flange_fk_matches_franka_dh(arm):
    model, data = arm
    rng = np.random.default_rng(0)
    configs = [np.zeros(7).clip(panda.Q_MIN, panda.Q_MAX), panda.HOME, panda.Q_MIN, panda.Q_MAX]
    configs += list(rng.uniform(panda.Q_MIN, panda.Q_MAX, size=(20, 7)))
    for q in configs:
        data.qpos[panda.arm_qpos_ids(model)] = q
        mujoco.mj_kinematics(model, data)
        T_sim, T_dh = site_pose(model, data, panda.FLANGE_SITE), dh_flange_pose(q)
        assert np.linalg.norm(T_sim[:3, 3] - T_dh[:3, 3]) <= 1e-3
        assert rotation_angle(T_sim[:3, :3], T_dh[:3, :3]) <= 1e-3
        # The DH chain itself is published to far better than 1 mm; we match it to round-off.
        assert np.allclose(T_sim, T_dh, atol=1e-9)


def test_known_flange_position_at_ready_pose(arm):
    model, data = arm
    # Franka's "ready" pose puts the flange at x = 0.307, z = 0.590 (published FK value).
    data.qpos[panda.arm_qpos_ids(model)] = [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site(panda.FLANGE_SITE).xpos, [0.3069, 0.0, 0.5903], atol=1e-3)


def test_joint_limits_and_actuators_match_datasheet(arm):
    model, _ = arm
    for i, name in enumerate(panda.ARM_JOINTS):
        j = model.joint(name)
        assert j.limited[0] == 1
        np.testing.assert_allclose(j.range, [panda.Q_MIN[i], panda.Q_MAX[i]], atol=1e-12)
        a = model.actuator(panda.ARM_ACTUATORS[i])
        assert a.trnid[0] == j.id
        np.testing.assert_allclose(a.ctrlrange, j.range, atol=1e-12)
        np.testing.assert_allclose(a.forcerange, [-panda.TAU_MAX[i], panda.TAU_MAX[i]])
        assert a.gainprm[0] > 0 and a.biasprm[1] == -a.gainprm[0] and a.biasprm[2] < 0  # PD servo
    assert all(model.body_gravcomp[model.body(b).id] == 1 for b in panda.LINK_BODIES[1:])
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.timestep == 0.002
    assert np.all(panda.V_MAX > 0) and np.all(panda.A_MAX > 0) and np.all(panda.J_MAX > 0)
    np.testing.assert_allclose(panda.J_MAX / panda.A_MAX, 500.0)  # Franka's table ratio


def test_home_is_inside_limits_and_matches_keyframe():
    assert np.all(panda.HOME > panda.Q_MIN) and np.all(panda.HOME < panda.Q_MAX)
    model = panda.panda_spec().compile()
    key = model.key(panda.HOME_KEY)
    np.testing.assert_allclose(key.qpos[panda.arm_qpos_ids(model)], panda.HOME)
    np.testing.assert_allclose(key.ctrl[panda.arm_actuator_ids(model)], panda.HOME)


def test_fingers_and_tcp_frame(arm):
    model, data = arm
    for name in panda.FINGER_JOINTS:
        np.testing.assert_allclose(model.joint(name).range, [0.0, panda.FINGER_MAX])
    assert panda.gripper_width(model, data) == pytest.approx(panda.MAX_WIDTH)
    T_flange_tcp = invert(site_pose(model, data, panda.FLANGE_SITE)) @ site_pose(model, data, panda.TCP_SITE)
    np.testing.assert_allclose(T_flange_tcp, panda.T_FLANGE_TCP, atol=1e-9)
    assert T_flange_tcp[2, 3] == pytest.approx(0.1034)
    # x = closing direction: the fingers slide along the TCP x axis.
    x_tcp = data.site(panda.TCP_SITE).xmat.reshape(3, 3)[:, 0]
    left = model.joint(panda.FINGER_JOINTS[0]).id
    assert abs(abs(np.dot(data.xaxis[left], x_tcp)) - 1.0) < 1e-9
    # Hand mounted at -45 deg about the flange z axis.
    T_flange_hand = invert(site_pose(model, data, panda.FLANGE_SITE)) @ make_pose(
        data.body(panda.HAND_BODY).xmat.reshape(3, 3), data.body(panda.HAND_BODY).xpos)
    np.testing.assert_allclose(T_flange_hand, panda.T_FLANGE_HAND, atol=1e-9)


def _open_hand_boxes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each colliding geom's (min, max) corners in the hand frame, fingers fully open, mm."""
    model = panda.hand_spec().compile()
    data = mujoco.MjData(model)
    for joint in panda.FINGER_JOINTS:
        data.qpos[model.joint(joint).qposadr[0]] = panda.FINGER_MAX
    mujoco.mj_forward(model, data)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    boxes = {}
    for g in np.flatnonzero((model.geom_contype | model.geom_conaffinity) > 0):
        corners = (signs * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        boxes[model.geom(g).name] = (corners.min(axis=0) * 1000, corners.max(axis=0) * 1000)
    return boxes


def test_open_hand_has_the_published_dimensions():
    boxes = _open_hand_boxes()
    lo, hi = boxes[panda.PAD_GEOMS[0]]
    np.testing.assert_allclose([lo[2], hi[2]], [94.4, 112.9], atol=1e-6)  # Franka's rubber tip
    np.testing.assert_allclose(hi[2] - lo[2], panda.PAD_HEIGHT * 1000, atol=1e-6)
    np.testing.assert_allclose([hi[0] - lo[0], lo[1]], [17.5, 40.0], atol=1e-6)  # inner face at 40 mm
    assert lo[2] < panda.TCP_OFFSET * 1000 < hi[2]
    # The casing: 63 mm deep at the flange, 40 mm below z = 20 mm, flat at the finger joints.
    casing = [boxes[n] for n in ("hand_flange", "hand_palm")]
    np.testing.assert_allclose([c[1][0] - c[0][0] for c in casing], [63.0, 40.0], atol=1e-6)
    assert max(c[1][2] for c in casing) == pytest.approx(58.4)
    # The camera bracket reaches the palm's face and carries the housing.
    assert boxes["camera_bracket"][0][0] == pytest.approx(boxes["hand_palm"][1][0])
    assert boxes["camera_bracket"][1][0] == pytest.approx(boxes["camera_housing"][0][0])
    # Nothing of the hand lies between the open fingers' inner faces at the pads' height.
    for lo, hi in boxes.values():
        assert not (hi[2] > 94.4 and lo[1] < 40.0 - 1e-6 and hi[1] > -40.0 + 1e-6)


def test_wrist_camera_mount(arm):
    model, data = arm
    cam = model.camera(panda.CAMERA).id
    T_world_hand = make_pose(data.body(panda.HAND_BODY).xmat.reshape(3, 3), data.body(panda.HAND_BODY).xpos)
    T_world_cam = make_pose(data.cam_xmat[cam].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0]), data.cam_xpos[cam])
    T_hand_cam = invert(T_world_hand) @ T_world_cam
    np.testing.assert_allclose(T_hand_cam, panda.T_HAND_CAM, atol=1e-9)
    off_axis = np.linalg.norm(T_hand_cam[:2, 3])
    assert 0.05 <= off_axis <= 0.06
    assert T_hand_cam[2, 3] < panda.TCP_OFFSET  # behind the fingertips
    np.testing.assert_allclose(T_hand_cam[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)  # looks along approach


def test_arm_holds_home_and_tracks_streamed_setpoints(arm):
    model, _ = arm
    data = mujoco.MjData(model)
    ids, act = panda.arm_qpos_ids(model), panda.arm_actuator_ids(model)
    data.qpos[ids] = data.ctrl[act] = panda.HOME
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos[ids] - panda.HOME).max() < 1e-4  # gravity compensated
    # Joint-position setpoints integrated from a 0.3 rad/s velocity command are tracked closely.
    v = np.full(7, 0.3) * np.sign(np.where(panda.HOME > 0, -1.0, 1.0))
    for _ in range(500):
        data.ctrl[act] += v * model.opt.timestep
        mujoco.mj_step(model, data)
    assert np.abs(data.ctrl[act] - data.qpos[ids]).max() < 0.01
    np.testing.assert_allclose(data.qvel[panda.arm_dof_ids(model)], v, atol=0.01)


def _squeeze_force(model: mujoco.MjModel, data: mujoco.MjData, box_geom: int) -> list[float]:
    """Normal contact force (N) between each finger and the box."""
    forces = {b: 0.0 for b in panda.FINGER_BODIES}
    wrench = np.zeros(6)
    for i, c in enumerate(data.contact[: data.ncon]):
        other = c.geom2 if c.geom1 == box_geom else c.geom1 if c.geom2 == box_geom else None
        body = model.body(model.geom_bodyid[other]).name if other is not None else None
        if body in forces:
            mujoco.mj_contactForce(model, data, i, wrench)
            forces[body] += wrench[0]
    return list(forces.values())


@pytest.mark.parametrize("force", [20.0, 50.0])
def test_hand_closes_on_box_with_configured_force(force):
    half = 0.025  # a 5 cm wide box between the fingers

    def add_box(spec: mujoco.MjSpec) -> None:
        body = spec.worldbody.add_body(name="box", pos=[0.0, 0.0, 0.3])
        body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, half, 0.02])

    model, data = world.compile_world(world.free_hand_spec(objects=[add_box], grasp_force=force))
    # TCP on the box centre, closing direction (tcp x) along the box's y (its width).
    T_tcp = make_pose(np.column_stack([[0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]]), [0.0, 0.0, 0.3])
    world.set_free_hand_pose(model, data, T_tcp, teleport=True)
    data.ctrl[model.actuator(panda.GRIPPER_ACTUATOR).id] = panda.GRASP_CTRL
    for _ in range(750):
        mujoco.mj_step(model, data)
    assert panda.gripper_width(model, data) == pytest.approx(2 * half, abs=2e-3)
    for f in _squeeze_force(model, data, model.geom("box").id):
        assert f == pytest.approx(force, rel=0.05)
    panda.set_grasp_force(model, 2 * force if force < 35 else force / 2)
    for _ in range(500):
        mujoco.mj_step(model, data)
    new = model.actuator(panda.GRIPPER_ACTUATOR).forcerange[1]
    for f in _squeeze_force(model, data, model.geom("box").id):
        assert f == pytest.approx(new, rel=0.05)


def test_free_hand_lifts_a_box_off_the_table():
    def add_box(spec: mujoco.MjSpec) -> None:
        body = spec.worldbody.add_body(name="box", pos=[0.5, 0.0, 0.03])
        body.add_freejoint()
        body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.025, 0.03], mass=0.3)

    model, data = world.compile_world(world.free_hand_spec(objects=[add_box], grasp_force=30.0))
    down = np.column_stack([[0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]])  # top-down grasp
    world.set_free_hand_pose(model, data, make_pose(down, [0.5, 0.0, 0.04]), teleport=True)
    for _ in range(50):
        mujoco.mj_step(model, data)
    data.ctrl[model.actuator(panda.GRIPPER_ACTUATOR).id] = panda.GRASP_CTRL
    for _ in range(500):
        mujoco.mj_step(model, data)
    for k in range(1, 501):  # lift 10 cm in 1 s
        world.set_free_hand_pose(model, data, make_pose(down, [0.5, 0.0, 0.04 + 0.1 * k / 500]))
        mujoco.mj_step(model, data)
    for _ in range(250):
        mujoco.mj_step(model, data)
    assert data.body("box").xpos[2] == pytest.approx(0.13, abs=0.01)
    assert panda.gripper_width(model, data) == pytest.approx(0.05, abs=2e-3)


def test_free_hand_geometry_is_the_arms_hand(arm):
    arm_model, _ = arm
    hand_model, _ = world.compile_world(world.free_hand_spec())

    def hand_geoms(m: mujoco.MjModel) -> dict:
        bodies = {m.body(b).id for b in (panda.HAND_BODY, *panda.FINGER_BODIES)}
        return {m.geom(g).name: (m.geom_type[g], *m.geom_size[g], *m.geom_pos[g], *m.geom_quat[g],
                                 *m.geom_friction[g], m.geom_condim[g])
                for g in range(m.ngeom) if m.geom_bodyid[g] in bodies}

    assert hand_geoms(arm_model) == hand_geoms(hand_model)
    assert len(hand_geoms(arm_model)) == 12  # 2 casing, 2 camera, 4 per finger


def test_bad_gripper_inputs_raise():
    model = panda.hand_spec().compile()
    for bad in (0.0, -5.0, 71.0, float("nan")):
        with pytest.raises(InputError, match="grasp force"):
            panda.set_grasp_force(model, bad)
        with pytest.raises(InputError, match="grasp force"):
            panda.panda_spec(grasp_force=bad)
    for bad in (-0.001, 0.081):
        with pytest.raises(InputError, match="width"):
            panda.check_width(bad)
    with pytest.raises(InputError, match="arm_q"):
        world.compile_world(world.world_spec(), arm_q=panda.Q_MAX + 0.1)
