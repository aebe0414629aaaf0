"""The table check: the arm's deepest reach below the table top, from the robot model alone."""

import mujoco
import numpy as np

from nbv_mj.geometry import make_pose
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.robot import panda
from nbv_mj.robot.table_clearance import TableClearance

DOWN = np.diag([1.0, -1.0, -1.0])


def _q_at(z: float) -> np.ndarray:
    result = robot_only_ik().solve(make_pose(DOWN, [0.5, 0.0, z]), panda.HOME)
    assert result.reachable
    return result.q


def test_the_depth_below_the_table_follows_the_hand():
    table = TableClearance()
    assert table.depth(panda.HOME) == 0.0  # the base link stands on the table: not counted
    high, low, lower = _q_at(0.05), _q_at(-0.01), _q_at(-0.02)
    assert table.depth(high) == 0.0
    assert 0.01 <= table.depth(low) < table.depth(lower)  # the pads reach below the TCP
    assert table.depth(np.stack([high, lower])) == table.depth(lower)  # the deepest of several
    assert TableClearance(height=0.05).depth(high) > 0.0  # a table 5 cm higher meets the hand


def _mujoco_depth(q: np.ndarray, height: float) -> float:
    """The same depth from MuJoCo's collision of the model with a plane."""
    spec = panda.panda_spec()
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, height],
                            contype=1, conaffinity=2)  # meets the robot's geoms (contype 2, conaffinity 1)
    m = spec.compile()
    d = mujoco.MjData(m)
    for joint in panda.FINGER_JOINTS:
        d.qpos[m.joint(joint).qposadr[0]] = panda.FINGER_MAX
    d.qpos[panda.arm_qpos_ids(m)] = q
    mujoco.mj_forward(m, d)
    base = set(np.flatnonzero(m.geom_bodyid == m.body(panda.LINK_BODIES[0]).id).tolist())
    plane = m.geom("table").id
    depths = [-c.dist for c in d.contact[:d.ncon] if plane in (c.geom1, c.geom2)
              and not ({int(c.geom1), int(c.geom2)} & base)]
    return max([0.0, *depths])


def test_the_closed_form_depth_is_mujocos_collision_depth():
    # Random arm configurations against a table raised so that many reach into it.
    rng = np.random.default_rng(0)
    table = TableClearance(height=0.3)
    qs = rng.uniform(panda.Q_MIN, panda.Q_MAX, size=(40, 7))
    ours = np.array([table.depth(q) for q in qs])
    theirs = np.array([_mujoco_depth(q, 0.3) for q in qs])
    assert (ours > 0).sum() >= 10  # the comparison covers real penetrations
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_the_stacked_lowest_points_are_each_configurations_own():
    rng = np.random.default_rng(1)
    table = TableClearance()
    qs = rng.uniform(panda.Q_MIN, panda.Q_MAX, size=(6, 7))
    stacked = table.lowest(qs)
    assert stacked.shape == (6, len(table.geoms))
    for q, row in zip(qs, stacked):
        np.testing.assert_array_equal(table.lowest(q)[0], row)
