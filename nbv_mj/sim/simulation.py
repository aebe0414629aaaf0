"""A built scene: MuJoCo model and data for a :class:`~nbv_mj.sim.scene.Scene`, plus ground truth.

Ground truth here (object poses, bounding boxes, contacts) is what the simulator knows and the
policy does not; the policy sees the world only through :class:`nbv_mj.robot.sim_robot.SimRobot`.
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

from nbv_mj.geometry import Intrinsics
from nbv_mj.sim import panda
from nbv_mj.sim.objects import ObjectModel, add_object
from nbv_mj.sim.scene import PlacedObject, Scene
from nbv_mj.sim.world import TABLE_GEOM, build_world

ROBOT_ROOT_BODY = "link0"  # the Panda base link; every robot body descends from it
FINGER_BODIES = ("left_finger", "right_finger")


class Simulation:
    """MuJoCo model/data of one scene; object bodies are named after the scene's objects."""

    def __init__(self, scene: Scene, models: Mapping[str, ObjectModel],
                 intrinsics: Intrinsics | None = None, grasp_force: float = panda.DEFAULT_GRASP_FORCE,
                 extra_hooks: tuple = ()) -> None:
        self.scene = scene
        self.intrinsics = intrinsics or Intrinsics()
        hooks = [_object_hook(o, models[o.model]) for o in scene.objects] + list(extra_hooks)
        self.model, self.data = build_world(hooks, self.intrinsics, arm_q=scene.arm_q,
                                            grasp_force=grasp_force)
        self.object_body_ids = {o.name: self.model.body(o.name).id for o in scene.objects}
        self._body_geoms = {name: np.flatnonzero((self.model.geom_bodyid == bid)
                                                 & (self.model.geom_contype | self.model.geom_conaffinity > 0))
                            for name, bid in self.object_body_ids.items()}
        self.robot_geoms = _robot_geoms(self.model)
        fingers = [self.model.body(b).id for b in FINGER_BODIES]
        self.finger_geoms = np.flatnonzero(np.isin(self.model.geom_bodyid, fingers))
        self.table_geom = self.model.geom(TABLE_GEOM).id

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def settle(self, max_time: float = 2.0, speed_tolerance: float = 5e-3, min_time: float = 0.5) -> float:
        """Step until every object has been at rest for 0.1 s (after at least ``min_time``, so
        objects released at rest get to fall) or ``max_time``; returns the simulated time used."""
        t0 = self.data.time
        steps = int(0.05 / self.model.opt.timestep)
        calm = 0
        while self.data.time - t0 < max_time:
            self.step(steps)
            calm = calm + 1 if self.max_object_speed() < speed_tolerance else 0
            if calm >= 2 and self.data.time - t0 >= min_time:
                break
        return self.data.time - t0

    def max_object_speed(self) -> float:
        speeds = [np.linalg.norm(self.data.cvel[bid]) for bid in self.object_body_ids.values()]
        return float(max(speeds, default=0.0))

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position and (w, x, y, z) quaternion of an object body in the base frame."""
        bid = self.object_body_ids[name]
        return self.data.xpos[bid].copy(), self.data.xquat[bid].copy()

    def object_bbox(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (base frame) of an object's collision geometry."""
        points = [self._geom_points(g) for g in self._body_geoms[name]]
        pts = np.concatenate(points)
        return pts.min(axis=0), pts.max(axis=0)

    def _geom_points(self, geom: int) -> np.ndarray:
        m, d = self.model, self.data
        R, p = d.geom_xmat[geom].reshape(3, 3), d.geom_xpos[geom]
        mesh = m.geom_dataid[geom]
        if m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH and mesh >= 0:
            start, count = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            local = m.mesh_vert[start:start + count]
        else:  # primitives: the corners of their local bounding box
            local = np.array(np.meshgrid(*[[-s, s] for s in m.geom_aabb[geom][3:]])).reshape(3, -1).T
            local = local + m.geom_aabb[geom][:3]
        return local @ R.T + p

    def settled_scene(self) -> Scene:
        """The scene with every object's pose replaced by its current simulated pose."""
        objs = []
        for o in self.scene.objects:
            pos, quat = self.object_pose(o.name)
            objs.append(PlacedObject(o.name, o.model, tuple(pos.tolist()), tuple(quat.tolist()), o.scale))
        s = self.scene
        return Scene(s.kind, s.seed, s.object_set, tuple(objs), s.arm_q, s.target, s.bbox_min, s.bbox_max,
                     dict(s.extras))

    def contacts_between(self, geoms_a: np.ndarray, geoms_b: np.ndarray, depth: float = 0.0,
                         data: mujoco.MjData | None = None) -> int:
        """Active contacts between two geom sets penetrating deeper than ``depth`` (in ``data``)."""
        d = self.data if data is None else data
        a, b = set(geoms_a.tolist()), set(geoms_b.tolist())
        n = 0
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist < -depth and ((g1 in a and g2 in b) or (g1 in b and g2 in a)):
                n += 1
        return n

    def object_geoms(self, name: str) -> np.ndarray:
        return self._body_geoms[name]


def _object_hook(obj: PlacedObject, model: ObjectModel):
    return lambda spec: add_object(spec, model, obj.name, obj.position, obj.quaternion, obj.scale)


def _robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Colliding geoms of the arm and hand (every body below the robot's base link)."""
    root = model.body(ROBOT_ROOT_BODY).id
    bodies = [b for b in range(model.nbody) if _descends_from(model, b, root)]
    mask = np.isin(model.geom_bodyid, bodies) & ((model.geom_contype | model.geom_conaffinity) > 0)
    return np.flatnonzero(mask)


def _descends_from(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return body == root
