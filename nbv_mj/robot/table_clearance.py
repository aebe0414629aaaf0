"""Does the arm reach into its table? A kinematic check of joint configurations against the
table top, the plane z = 0 of the base frame (:mod:`nbv_mj.workspace`), which the robot knows
without seeing it.

The arm's links and the open hand (casing, fingers, camera mount: every colliding geom of the
Panda model but the base link, which stands on the table) are posed at each configuration,
and MuJoCo's collision against the plane gives their depth below it.
"""

from __future__ import annotations

import mujoco
import numpy as np
import numpy.typing as npt

from nbv_mj.robot import panda


class TableClearance:
    """The deepest reach of the open-handed arm below the table top, over joint configurations."""

    def __init__(self, height: float = 0.0) -> None:
        spec = panda.panda_spec()
        # Robot geoms have contype 2 and conaffinity 1, so a plane of contype 1 and conaffinity
        # 2 meets them and they never meet each other.
        spec.worldbody.add_geom(name="table_plane", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
                                pos=[0.0, 0.0, height], contype=1, conaffinity=2)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._plane = m.geom("table_plane").id
        self._arm = panda.arm_qpos_ids(m)
        for joint in panda.FINGER_JOINTS:  # the hand approaches fully open
            self.data.qpos[m.joint(joint).qposadr[0]] = panda.FINGER_MAX
        self._mounted = np.flatnonzero(m.geom_bodyid == m.body(panda.LINK_BODIES[0]).id)

    def depth(self, qs: npt.ArrayLike) -> float:
        """Deepest penetration (m, >= 0) of any arm or hand geom into the table over the (k, 7)
        configurations ``qs``."""
        m, d = self.model, self.data
        deepest = 0.0
        for q in np.atleast_2d(np.asarray(qs, dtype=np.float64)):
            d.qpos[self._arm] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for c in d.contact[:d.ncon]:
                pair = (int(c.geom1), int(c.geom2))
                if self._plane in pair and not np.isin(pair, self._mounted).any():
                    deepest = max(deepest, -float(c.dist))
        return deepest
