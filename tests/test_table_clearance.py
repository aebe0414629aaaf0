"""The table check: the arm's deepest reach below the table top, from the robot model alone."""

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
    # a table 5 cm higher meets the hand 5 cm above
    assert TableClearance(height=0.05).depth(high) > 0.0
