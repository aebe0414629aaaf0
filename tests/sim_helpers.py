"""Helpers for tests that build scenes by hand: box objects and empty scenes."""

from __future__ import annotations

from pathlib import Path

import mink
import numpy as np
import trimesh

from nbv_mj.robot import panda
from nbv_mj.sim.meshes import mass_summary, write_obj
from nbv_mj.sim.objects import ObjectModel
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
