"""Fixtures shared by several test files: hand-built objects and scenes (boxes, VGN's layout, an
L-shape, a drop on a plane), a two-box scene, a generated-layout box set with its datagen
config, an untrained VGN, and stand-ins for the IK and the camera's QP.

Helpers that tests call with their own arguments come as fixtures that return the function, so
no test file imports another."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nbv_mj.geometry import make_pose
from nbv_mj.robot import panda
from nbv_mj.robot.ik import IKResult


class HeightLimitedIK:
    """A stand-in IK that reaches every pose below ``max_z`` and nothing above it."""

    def __init__(self, max_z: float) -> None:
        self.max_z = max_z
        self.solved: list[np.ndarray] = []

    def solve(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        self.solved.append(T[:3, 3].copy())
        return IKResult(np.full(7, T[2, 3]), bool(T[2, 3] < self.max_z), 0.0, 0.0, 1)

    solve_checked = solve  # PoseIK's unchecked twin, for poses built from checked ones

    def forward_batch(self, qs: np.ndarray) -> np.ndarray:
        far = make_pose(np.eye(3), [10.0, 10.0, 10.0])  # far outside every map: paths stay free
        return np.repeat(far[None], len(qs), axis=0)


@pytest.fixture
def height_limited_ik() -> type[HeightLimitedIK]:
    """:class:`HeightLimitedIK`, to build with the height a test needs."""
    return HeightLimitedIK


@pytest.fixture(scope="session")
def tilted_tcp_pose():
    """``tilted_tcp_pose(deg)``: a TCP pose at (0.5, 0, 0.03), closing along y, its approach tilted
    ``deg`` from straight down (towards +x)."""
    def pose(deg: float) -> np.ndarray:
        a = np.radians(deg)
        x = np.array([0.0, 1.0, 0.0])
        z = np.array([np.sin(a), 0.0, -np.cos(a)])
        return make_pose(np.column_stack([x, np.cross(z, x), z]), [0.50, 0.0, 0.03])

    return pose


@pytest.fixture(scope="session")
def grid_with_block():
    """``grid_with_block(lo_voxel, hi_voxel, observed=True, n=40)``: the (values, weights) of an
    n^3 TSDF of free observed space with one solid block, its band observed negative (or, with
    ``observed=False``, unknown)."""
    def grid(lo_voxel, hi_voxel, observed: bool = True, n: int = 40):
        values = np.ones((n, n, n), np.float32)
        weights = np.ones((n, n, n), np.float32)
        block = tuple(slice(a, b) for a, b in zip(lo_voxel, hi_voxel))
        values[block] = -1.0
        if not observed:
            weights[block] = 0.0
        return values, weights

    return grid


def _box_model(folder: Path, name: str, size: tuple[float, float, float], mass: float = 0.15):
    """A box object (one convex part) of ``size`` (x, y, z) in metres, centred on its origin."""
    import trimesh

    from nbv_mj.sim.meshes import mass_summary, write_obj
    from nbv_mj.sim.objects import ObjectModel

    mesh = trimesh.creation.box(size)
    path = Path(folder) / f"{name}_collision.obj"
    write_obj(path, mesh)
    props = mass_summary([mesh], mass)
    return ObjectModel(name=name, visual_mesh=None, collision_meshes=(path,), mass=mass,
                       com=tuple(props["com"]), inertia=tuple(props["inertia"]),
                       aabb_min=tuple(props["aabb_min"]), aabb_max=tuple(props["aabb_max"]),
                       radius_xy=float(props["radius_xy"]), category="box", source=str(folder))


def _resting_box(name: str, model, x: float, y: float, yaw: float = 0.0):
    """``model`` standing on the table at (x, y) with yaw ``yaw`` (rad)."""
    from nbv_mj.sim.scenes.model import PlacedObject

    z = -model.aabb_min[2] + 1e-4
    quat = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
    return PlacedObject(name, model.name, (x, y, z), quat)


def _hand_scene(objects: tuple, arm_q=panda.HOME):
    """A scene of hand-placed objects with the arm at ``arm_q``."""
    from nbv_mj.sim.scenes.model import Scene

    return Scene("yaml", 0, "test", objects, tuple(np.asarray(arm_q, dtype=float).tolist()))


@pytest.fixture(scope="session")
def box_model():
    """``box_model(folder, name, size, mass=0.15)``: a box :class:`ObjectModel` (one convex part)."""
    return _box_model


@pytest.fixture(scope="session")
def resting_box():
    """``resting_box(name, model, x, y, yaw=0.0)``: a :class:`PlacedObject` standing on the table."""
    return _resting_box


@pytest.fixture(scope="session")
def hand_scene():
    """``hand_scene(objects, arm_q=HOME)``: a :class:`Scene` of hand-placed objects."""
    return _hand_scene


@pytest.fixture(scope="session")
def two_boxes(tmp_path_factory):
    """A tall box in front of a small target box, the target named: (scene, models)."""
    folder = tmp_path_factory.mktemp("boxes")
    big = _box_model(folder, "big", (0.06, 0.12, 0.14))
    small = _box_model(folder, "small", (0.04, 0.05, 0.05))
    scene = _hand_scene((_resting_box("front", big, 0.47, 0.0), _resting_box("target", small, 0.56, 0.02)))
    return scene.__class__(**{**scene.__dict__, "target": "target"}), {"big": big, "small": small}


@pytest.fixture(scope="session")
def untrained_vgn():
    """A seeded, untrained VGN on the CPU (one thread)."""
    import torch

    from nbv_mj.grasping.detection import VGN
    from nbv_mj.grasping.network import VGNNet

    torch.manual_seed(0)
    torch.set_num_threads(1)
    return VGN.from_network(VGNNet())


@pytest.fixture
def no_qp():
    """Stands in for the ``mink`` module where the camera's differential IK uses it: every QP has
    no solution (``monkeypatch.setattr(diff_ik, "mink", no_qp)``)."""
    import mink

    class NoQP:
        def __getattr__(self, name: str):
            return getattr(mink, name)

        @staticmethod
        def solve_ik(*args, **kwargs):
            raise mink.NoSolutionFound("daqp")

    return NoQP()


def _drop_objects(objects: list, seconds: float = 1.5, scale: float = 1.0, visual: bool = False):
    """Place objects upright 5 mm above a plane, 15 cm apart; simulate; return (model, data,
    start positions)."""
    import mujoco

    from nbv_mj.sim.objects import add_object

    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    for k, obj in enumerate(objects):
        lo, _ = obj.bounds(scale)
        add_object(spec, obj, f"obj{k}", pos=[0.15 * k, 0, 0.005 - lo[2]], scale=scale,
                   visual=visual)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.xpos[1:].copy()
    mujoco.mj_step(model, data, int(seconds / model.opt.timestep))
    return model, data, start


def _assert_settled(data, start: np.ndarray, upright: bool = True) -> None:
    """The dropped objects of ``drop_objects`` came to rest where they fell (and upright)."""
    assert np.isfinite(data.qpos).all()
    assert np.abs(data.qvel).max() < 0.05, "objects still move after settling"
    drift = np.linalg.norm(data.xpos[1:, :2] - start[:, :2], axis=1)
    assert drift.max() < 0.02, f"objects slid {drift.max():.3f} m"
    assert (data.xpos[1:, 2] > start[:, 2] - 0.02).all(), "objects sank or fell"
    if upright:
        body_z = data.xmat[1:].reshape(-1, 3, 3)[:, :, 2]
        assert (body_z[:, 2] > 0.99).all(), "upright objects tipped over"


@pytest.fixture(scope="session")
def drop_objects():
    """``drop_objects(objects, seconds=1.5, scale=1.0, visual=False)``: the objects dropped on a
    plane, 15 cm apart: (model, data, start positions)."""
    return _drop_objects


@pytest.fixture(scope="session")
def assert_settled():
    """``assert_settled(data, start, upright=True)``: the dropped objects came to rest where they
    fell (and upright)."""
    return _assert_settled


_VGN_URDF = """<?xml version="1.0"?>
<robot name="{name}"><link name="base_link">
  <inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
  </inertial>
  <visual><geometry><mesh filename="{name}_visual.obj"/></geometry></visual>
  <collision><geometry><mesh filename="{name}_collision.obj" {scale}/></geometry></collision>
</link></robot>
"""


def _write_vgn_object(folder: Path, name: str, mesh, mass: float = 0.1, scale: str = "") -> Path:
    """An object in VGN's layout (URDF, visual and collision mesh) in ``folder``; its URDF."""
    from nbv_mj.sim.meshes import write_obj

    write_obj(folder / f"{name}_visual.obj", mesh)
    write_obj(folder / f"{name}_collision.obj", mesh)
    path = folder / f"{name}.urdf"
    path.write_text(_VGN_URDF.format(name=name, mass=mass, scale=scale))
    return path


@pytest.fixture(scope="session")
def write_vgn_object():
    """``write_vgn_object(folder, name, mesh, mass=0.1, scale="")``: an object in VGN's layout
    (URDF, visual and collision mesh); its URDF's path."""
    return _write_vgn_object


@pytest.fixture
def l_shape():
    """A concave L-shaped prism (one closed component), 6 x 6 x 3 cm."""
    import trimesh

    outline = np.array([[0, 0], [0.06, 0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.06], [0, 0.06]])
    n = len(outline)
    verts = np.vstack([np.c_[outline, np.zeros(n)], np.c_[outline, np.full(n, 0.03)]])
    faces = [[0, 2, 1], [0, 3, 2], [0, 5, 3], [3, 5, 4]]  # bottom, split at the inner corner
    faces += [[n + a, n + c, n + b] for a, b, c in faces]
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    mesh = trimesh.Trimesh(verts, faces, process=True)
    mesh.fix_normals()
    return mesh


DATAGEN_BOXES = {"box_a": (0.05, 0.03, 0.08), "box_b": (0.04, 0.045, 0.06)}  # extents x, y, z (m)


@pytest.fixture(scope="session")
def box_set(tmp_path_factory) -> Path:
    """A generated-layout object set of two upright boxes (base at z = 0), ``DATAGEN_BOXES``."""
    import trimesh

    from nbv_mj.sim.meshes import mass_summary, write_obj
    from nbv_mj.sim.object_sets import MANIFEST_FORMAT, MANIFEST_NAME

    folder = tmp_path_factory.mktemp("box_set")
    entries = []
    for name, ext in DATAGEN_BOXES.items():
        mesh = trimesh.creation.box(extents=ext)
        mesh.apply_translation([0.0, 0.0, ext[2] / 2])
        write_obj(folder / f"{name}.obj", mesh)
        entries.append({"name": name, "visual": f"{name}.obj", "collision": [f"{name}.obj"],
                        "mass": 0.2, "category": "box", **mass_summary([mesh], 0.2)})
    (folder / MANIFEST_NAME).write_text(json.dumps({"format": MANIFEST_FORMAT, "objects": entries}))
    return folder


@pytest.fixture(scope="module")
def box_world(box_set):
    """A :class:`GraspWorld` of box_a standing alone at (0.5, 0) with datagen's camera (one per
    test module)."""
    from nbv_mj.sim.object_sets import load_object_set
    from nbv_mj.sim.scenes.model import PlacedObject, Scene
    from nbv_mj.training.datagen import DatagenConfig
    from nbv_mj.training.grasp_trial import GraspWorld
    from nbv_mj.training.rig import camera_hook

    models = {m.name: m for m in load_object_set(box_set)}
    box = PlacedObject("object_0", "box_a", (0.5, 0.0, 0.0), (1, 0, 0, 0))
    scene = Scene("packed", 0, str(box_set), (box,), (0.0,) * 7)
    return GraspWorld(scene, models, extra_hooks=(camera_hook(DatagenConfig().intrinsics),))


@pytest.fixture(scope="session")
def datagen_config(box_set):
    """``datagen_config(out, **changes)``: a tiny seeded :class:`DatagenConfig` on ``box_set``
    (packed, 12 grasps of 6 a scene, one worker, views 1-2, seed 3)."""
    from nbv_mj.training.datagen import DatagenConfig

    def make(out: Path, **changes) -> DatagenConfig:
        base = {"scene": "packed", "objects": str(box_set), "grasps": 12, "grasps_per_scene": 6,
                "workers": 1, "out": str(out), "seed": 3, "views": (1, 2), "progress": False}
        return DatagenConfig(**{**base, **changes})

    return make


@pytest.fixture(scope="module")
def untrained_net():
    """A seeded, untrained VGN network in eval mode (one per test module)."""
    import torch

    from nbv_mj.grasping.network import VGNNet

    torch.manual_seed(0)
    return VGNNet().eval()


@pytest.fixture(scope="session")
def fused_generated_scene():
    """Depth rendered in a generated packed scene (test split, seed 6) at 1/4 resolution, the
    initial view and a shifted one, fused into the policy's target-centred cube by the Warp
    kernel and by the numpy reference. A namespace: target, T_base_task, intrinsics, volume (the
    Warp TSDFVolume), values and weights (the reference's)."""
    from types import SimpleNamespace

    from nbv_mj.kernels import numpy_tsdf
    from nbv_mj.kernels.tsdf import TSDFVolume

    from nbv_mj.geometry import Intrinsics, invert
    from nbv_mj.policies.config import PolicyConfig
    from nbv_mj.policies.scene_map import task_frame
    from nbv_mj.sim.robot import SimRobot
    from nbv_mj.sim.scenes import make_scene
    from nbv_mj.sim.simulation import Simulation
    from nbv_mj.sim.targets import select_target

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
    return SimpleNamespace(target=target, T_base_task=T_base_task, intrinsics=intr, volume=volume,
                           values=values, weights=weights)
