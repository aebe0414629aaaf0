"""Helpers for tests that build objects and scenes by hand: box objects, objects in VGN's layout,
hand-placed scenes, and dropping objects on a plane."""

from __future__ import annotations

from pathlib import Path

import mink
import mujoco
import numpy as np
import trimesh

from nbv_mj.robot import panda
from nbv_mj.sim.meshes import mass_summary, write_obj
from nbv_mj.sim.objects import ObjectModel, add_object
from nbv_mj.sim.scenes.model import PlacedObject, Scene


def box_model(folder: Path, name: str, size: tuple[float, float, float],
              mass: float = 0.15) -> ObjectModel:
    """A box object (one convex part) of ``size`` (x, y, z) in metres, centred on its origin."""
    mesh = trimesh.creation.box(size)
    path = Path(folder) / f"{name}_collision.obj"
    write_obj(path, mesh)
    props = mass_summary([mesh], mass)
    return ObjectModel(name=name, visual_mesh=None, collision_meshes=(path,), mass=mass,
                       com=tuple(props["com"]), inertia=tuple(props["inertia"]),
                       aabb_min=tuple(props["aabb_min"]), aabb_max=tuple(props["aabb_max"]),
                       radius_xy=float(props["radius_xy"]), category="box", source=str(folder))


def resting_box(name: str, model: ObjectModel, x: float, y: float,
                yaw: float = 0.0) -> PlacedObject:
    """``model`` standing on the table at (x, y) with yaw ``yaw`` (rad)."""
    z = -model.aabb_min[2] + 1e-4
    quat = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
    return PlacedObject(name, model.name, (x, y, z), quat)


def hand_scene(objects: tuple[PlacedObject, ...], arm_q=panda.HOME) -> Scene:
    """A scene of hand-placed objects with the arm at ``arm_q``."""
    return Scene("yaml", 0, "test", objects, tuple(np.asarray(arm_q, dtype=float).tolist()))


class NoQP:
    """Stands in for the ``mink`` module where the camera's differential IK uses it: every QP
    has no solution (``monkeypatch.setattr(diff_ik, "mink", NoQP())``)."""

    def __getattr__(self, name: str):
        return getattr(mink, name)

    @staticmethod
    def solve_ik(*args, **kwargs):
        raise mink.NoSolutionFound("daqp")

def drop_objects(objects: list[ObjectModel], seconds: float = 1.5, scale: float = 1.0,
                 visual: bool = False) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    """Place objects upright 5 mm above a plane, 15 cm apart; simulate; return start pos."""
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


def assert_settled(data: mujoco.MjData, start: np.ndarray, upright: bool = True) -> None:
    """The dropped objects of ``drop_objects`` came to rest where they fell (and upright)."""
    assert np.isfinite(data.qpos).all()
    assert np.abs(data.qvel).max() < 0.05, "objects still move after settling"
    drift = np.linalg.norm(data.xpos[1:, :2] - start[:, :2], axis=1)
    assert drift.max() < 0.02, f"objects slid {drift.max():.3f} m"
    assert (data.xpos[1:, 2] > start[:, 2] - 0.02).all(), "objects sank or fell"
    if upright:
        body_z = data.xmat[1:].reshape(-1, 3, 3)[:, :, 2]
        assert (body_z[:, 2] > 0.99).all(), "upright objects tipped over"


VGN_URDF = """<?xml version="1.0"?>
<robot name="{name}"><link name="base_link">
  <inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
  </inertial>
  <visual><geometry><mesh filename="{name}_visual.obj"/></geometry></visual>
  <collision><geometry><mesh filename="{name}_collision.obj" {scale}/></geometry></collision>
</link></robot>
"""


def write_vgn_object(folder: Path, name: str, mesh: trimesh.Trimesh, mass: float = 0.1,
                     scale: str = "") -> Path:
    """An object in VGN's layout (URDF, visual and collision mesh) in ``folder``; its URDF."""
    write_obj(folder / f"{name}_visual.obj", mesh)
    write_obj(folder / f"{name}_collision.obj", mesh)
    path = folder / f"{name}.urdf"
    path.write_text(VGN_URDF.format(name=name, mass=mass, scale=scale))
    return path


def l_shape() -> trimesh.Trimesh:
    """A concave L-shaped prism (one closed component), 6 x 6 x 3 cm."""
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
