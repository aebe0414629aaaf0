"""Control benchmark: pose IK per solve, differential IK per control tick, ruckig timing.

Usage: ``MUJOCO_GL=egl python bench/bench_control.py [--json] [--targets N]``. Prints a table, or
with ``--json`` one JSON object per line (``name``, ``median_ms`` or ``value``, ``unit``, context).

- ``pose_ik_near_home``: one :class:`~nbv_mj.robot.ik.PoseIK` solve (seeded at home) per random
  reachable TCP pose (forward kinematics of home + up to 0.3 rad per joint); the foundation
  issue's target is 0.5 ms;
- ``pose_ik_views``: the 16 hemisphere view candidates over a 8 x 8 x 12 cm box, as the policy
  checks them in every update;
- ``pose_ik_unreachable``: 20 of those targets moved 1 m out of reach (the full iteration
  budget, from the seed only since it is home);
- ``diff_ik_tick``: mink's velocity QP with joint, velocity and collision limits for one
  control tick in a packed scene, and ``twist_tick`` that plus the tick's physics steps;
- ``grasp_plan_fresh``: the whole grasp motion's IK (pre-grasp, approach, grasp, lift;
  :func:`~nbv_mj.robot.grasp_execution.plan_grasp`) for top-down grasps around a box, each after
  the grasp pose's own solve from a seed elsewhere, as grasp selection plans a new grasp;
  ``grasp_replan`` the same grasps turned 2 degrees about the approach (what the next update's
  prediction typically moves) re-solved from their first plan
  (:func:`~nbv_mj.robot.grasp_execution.replan_grasp`), as selection does for a grasp it
  planned in the last update; ``grasp_replan_speedup`` is fresh over replan;
- ``ruckig_*``: timing a rest-to-rest joint motion (home to a pre-grasp) sampled at 2 ms.
"""

from __future__ import annotations

import argparse
import os
import sys

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _common import emit, machine, time_ms, timing, value  # noqa: E402

from nbv_mj.geometry import invert, make_pose  # noqa: E402
from nbv_mj.planning.views import ViewSphere  # noqa: E402
from nbv_mj.policies.loop import robot_only_ik  # noqa: E402
from nbv_mj.robot.grasp_execution import plan_grasp, replan_grasp  # noqa: E402
from nbv_mj.robot.ik import PoseIK  # noqa: E402
from nbv_mj.sim.robot import SimRobot  # noqa: E402
from nbv_mj.robot.trajectory import time_joint_path  # noqa: E402
from nbv_mj.robot import panda  # noqa: E402
from nbv_mj.sim.scenes.generate import generate_packed  # noqa: E402
from nbv_mj.sim.object_sets import load_object_set  # noqa: E402
from nbv_mj.sim.simulation import Simulation  # noqa: E402


def reachable_targets(ik: PoseIK, n: int, seed: int = 0) -> list[np.ndarray]:
    """TCP poses of random configurations near home (reachable by construction)."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(ik.model)
    poses = []
    for _ in range(n):
        data.qpos[ik.qpos_ids] = np.clip(panda.HOME + rng.uniform(-0.3, 0.3, 7),
                                         panda.Q_MIN + 0.05, panda.Q_MAX - 0.05)
        mujoco.mj_kinematics(ik.model, data)
        R = data.site_xmat[ik.site_id].reshape(3, 3)
        poses.append(make_pose(R, data.site_xpos[ik.site_id]))
    return poses


def view_targets() -> list[np.ndarray]:
    """TCP poses of the 16 view candidates over a typical target box."""
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    views = ViewSphere.around([0.46, -0.04, 0.0], [0.54, 0.04, 0.12]).candidates()
    return [T @ invert(T_tcp_cam) for T in views]


def bench_pose_ik(n: int, context: dict) -> list[dict]:
    ik = robot_only_ik()
    results = []
    near = reachable_targets(ik, n)
    beyond = [make_pose(T[:3, :3], T[:3, 3] + [1.0, 0.0, 0.0]) for T in near[:20]]
    for name, targets in (("pose_ik_near_home", near), ("pose_ik_views", view_targets()),
                          ("pose_ik_unreachable", beyond)):
        outcomes = [ik.solve(T, panda.HOME) for T in targets]
        it = iter(targets)
        samples = time_ms(lambda it=it: ik.solve(next(it), panda.HOME), len(targets), warmup=0)
        results.append(timing(name, samples, targets=len(targets),
                              reachable=sum(r.reachable for r in outcomes),
                              median_iterations=float(np.median([r.iterations for r in outcomes])),
                              **context))
    return results


def grasp_targets(n: int, seed: int = 0) -> list[np.ndarray]:
    """Top-down TCP poses over a box at (0.5, 0, 0.03), closing axes at random yaws."""
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        yaw = rng.uniform(-np.pi / 2, np.pi / 2)
        x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        z = np.array([0.0, 0.0, -1.0])
        poses.append(make_pose(np.column_stack([x, np.cross(z, x), z]),
                               [0.5, 0.0, 0.03] + rng.uniform(-0.04, 0.04, 3) * [1, 1, 0.5]))
    return poses


def bench_grasp_plans(n: int, context: dict) -> list[dict]:
    ik = robot_only_ik()
    seed = panda.HOME + np.array([0.3, 0.2, -0.2, 0.2, 0.1, -0.2, 0.3])  # the arm at some view
    targets = grasp_targets(n)
    turn = make_pose([[np.cos(0.035), -np.sin(0.035), 0], [np.sin(0.035), np.cos(0.035), 0], [0, 0, 1]], [0, 0, 0])

    def fresh(T: np.ndarray):
        at_grasp = ik.solve(T, seed)
        return plan_grasp(ik, T, at_grasp.q) if at_grasp.reachable else None

    plans = [fresh(T) for T in targets]
    pairs = [(T @ turn, plan) for T, plan in zip(targets, plans) if plan is not None]
    it = iter(targets)
    fresh_ms = time_ms(lambda: fresh(next(it)), len(targets), warmup=0)
    it2 = iter(pairs)
    replan_ms = time_ms(lambda: replan_grasp(ik, *next(it2)), len(pairs), warmup=0)
    replanned = sum(replan_grasp(ik, T, plan) is not None for T, plan in pairs)
    fresh_row = timing("grasp_plan_fresh", fresh_ms, targets=len(targets), planned=len(pairs), **context)
    replan_row = timing("grasp_replan", replan_ms, targets=len(pairs), planned=replanned, **context)
    return [fresh_row, replan_row,
            value("grasp_replan_speedup", fresh_row["median_ms"] / replan_row["median_ms"], "x", **context)]


def bench_diff_ik(ticks: int, context: dict) -> list[dict]:
    models = load_object_set("test")
    scene = generate_packed(models, 0, "test")
    sim = Simulation(scene, {m.name: m for m in models})
    robot = SimRobot(sim)
    try:
        twist = np.array([0.03, 0.02, -0.02, 0.0, 0.0, 0.2])
        pairs = len(robot.diff_ik.limits[-1].geom_id_pairs)

        def solve() -> None:
            robot.diff_ik.joint_velocities(sim.data.qpos, twist, robot.control_period)

        def tick() -> None:  # back and forth, so the arm stays near home
            robot.command_camera_twist(twist * np.sign(np.sin(robot.time())), robot.control_period)

        results = [timing("diff_ik_tick", time_ms(solve, ticks), collision_pairs=pairs, **context)]
        steps = round(robot.control_period / sim.model.opt.timestep)
        results.append(timing("twist_tick", time_ms(tick, ticks), physics_steps=steps, **context))
        return results
    finally:
        robot.camera.close()


def bench_ruckig(repeats: int, context: dict) -> list[dict]:
    start, goal = panda.HOME, panda.HOME + np.array([0.4, 0.3, -0.2, 0.35, 0.1, -0.3, 0.6])
    path = np.vstack([start, goal])
    limits = (panda.V_MAX, panda.A_MAX, panda.J_MAX, 0.002)
    samples = time_ms(lambda: time_joint_path(path, *limits), repeats)
    duration = (len(time_joint_path(path, *limits)) - 1) * 0.002
    five = np.linspace(start, goal, 5)
    samples5 = time_ms(lambda: time_joint_path(five, *limits, scale=0.2), repeats)
    return [timing("ruckig_home_to_pregrasp", samples, segments=1, **context),
            value("ruckig_home_to_pregrasp_duration", duration, "s", **context),
            timing("ruckig_approach_4_segments", samples5, segments=4, speed_scale=0.2, **context)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--targets", type=int, default=200, help="random IK targets near home")
    parser.add_argument("--ticks", type=int, default=200, help="timed control ticks")
    args = parser.parse_args()
    context = {**machine(), "mujoco": mujoco.__version__}
    # machine()'s "cpu" (the model name) would bind to timing()'s cpu-samples argument.
    context["cpu_model"] = context.pop("cpu")
    results = bench_pose_ik(args.targets, context) + bench_grasp_plans(args.targets // 4, context)
    results += bench_diff_ik(args.ticks, context)
    results += bench_ruckig(30, context)
    emit(results, args.json, note_keys=("targets", "reachable", "planned", "median_iterations",
                                        "collision_pairs", "physics_steps", "segments"))


if __name__ == "__main__":
    main()
