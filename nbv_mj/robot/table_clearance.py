"""Does the arm reach into its table? A kinematic check of joint configurations against the
table top, the plane z = 0 of the base frame (:mod:`nbv_mj.workspace`), which the robot knows
without seeing it.

The arm's links and the open hand (casing, fingers, camera mount: every colliding geom of the
Panda model but the base link, which stands on the table) are posed at each configuration by
MuJoCo's kinematics, and each geom's lowest point comes in closed form: the Panda's collision
geoms are boxes, capsules and cylinders. That is what MuJoCo's plane collision finds
(``tests/test_table_clearance.py`` compares them), without its collision pass.
"""

from __future__ import annotations

import mujoco
import numpy as np
import numpy.typing as npt

from nbv_mj.robot import panda

_BOX, _CAPSULE, _CYLINDER, _SPHERE = (int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                                      int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_SPHERE))


class TableClearance:
    """The deepest reach of the open-handed arm below the table top, over joint configurations."""

    def __init__(self, height: float = 0.0) -> None:
        self.height = height
        self.model = panda.panda_spec().compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm = panda.arm_qpos_ids(m)
        for joint in panda.FINGER_JOINTS:  # the hand approaches fully open
            self.data.qpos[m.joint(joint).qposadr[0]] = panda.FINGER_MAX
        colliding = (m.geom_contype | m.geom_conaffinity) > 0
        mounted = m.geom_bodyid == m.body(panda.LINK_BODIES[0]).id
        self.geoms = np.flatnonzero(colliding & ~mounted)
        types = m.geom_type[self.geoms]
        unknown = sorted({mujoco.mjtGeom(t).name for t in types} - {"mjGEOM_BOX", "mjGEOM_CAPSULE",
                                                                     "mjGEOM_CYLINDER", "mjGEOM_SPHERE"})
        if unknown:
            raise ValueError(f"the table check has no lowest point for robot geoms of type {unknown}")
        self._types = types
        self._size = m.geom_size[self.geoms]

    def lowest(self, qs: npt.ArrayLike) -> np.ndarray:
        """(K, G) height of each checked geom's lowest point at each row of the (K, 7) arm joints
        ``qs`` (m, base frame). The kinematics run per row, the closed forms once on the stack."""
        m, d = self.model, self.data
        qs = np.atleast_2d(np.asarray(qs, dtype=np.float64))
        z = np.empty((len(qs), len(self.geoms)))
        up = np.empty((len(qs), len(self.geoms), 3))  # world z of each local axis
        for k, q in enumerate(qs):
            d.qpos[self._arm] = q
            mujoco.mj_kinematics(m, d)
            z[k] = d.geom_xpos[self.geoms, 2]
            up[k] = d.geom_xmat[self.geoms].reshape(-1, 3, 3)[:, 2, :]
        s, t = self._size, self._types
        axis = np.abs(up[..., 2])  # of the local z axis, the capsule's and cylinder's
        low = np.where(t == _BOX, z - (np.abs(up) * s).sum(axis=-1), z - s[:, 0])  # spheres: z - r
        low = np.where(t == _CAPSULE, z - axis * s[:, 1] - s[:, 0], low)
        return np.where(t == _CYLINDER, z - axis * s[:, 1] - s[:, 0] * np.sqrt(np.maximum(0.0, 1.0 - axis**2)),
                        low)

    def depth(self, qs: npt.ArrayLike) -> float:
        """Deepest penetration (m, >= 0) of any arm or hand geom into the table over the (k, 7)
        configurations ``qs``."""
        return max(0.0, self.height - float(self.lowest(qs).min()))
