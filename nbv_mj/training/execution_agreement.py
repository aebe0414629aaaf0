"""Does a datagen label predict the arm? Each sampled labelled grasp of a datagen scene is
executed by the simulated Panda in the experiments' arm world, as an episode executes its
grasp (IK plan and entry, pre-grasp collision check, approach, close, lift, judge), and the
arm's outcome is set against the label.

The arm world is built once per scene from the same settled scene the free-hand world was
built from, and reset to its rest state before every grasp, so grasps never see each other.
A grasp the arm cannot reach (no IK plan, a colliding pre-grasp or a refused motion) has no
outcome and is counted apart, as an episode counts ``no_motion_plan``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from nbv_mj.errors import ConfigError
from nbv_mj.geometry import make_pose
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.robot.grasp_execution import GraspExecutionConfig, GraspMotionError, execute_grasp, plan_entry, plan_grasp
from nbv_mj.robot.ik import PoseIK
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.robot import SimRobot
from nbv_mj.sim.simulation import ArmCollisionChecker, Simulation
from nbv_mj.training.datagen import DatagenConfig, draw_scene, generate_scene
from nbv_mj.training.grasp_trial import Outcome
from nbv_mj.training.robust_labels import Perturbation
from nbv_mj.workspace import WORKSPACE

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def arm_outcome(sim: Simulation, robot: SimRobot, ik: PoseIK, T_base_tcp: np.ndarray,
                config: GraspExecutionConfig, target: str | None = None) -> str:
    """``succeeded`` or ``failed`` of the arm executing one grasp from the current state
    (success: an object held by both fingers, ``target`` where given, rose more than half the
    lift), or why it has no motion plan: ``no_ik``, ``pregrasp_collision`` or ``motion_refused``."""
    plan = plan_grasp(ik, T_base_tcp, robot.joint_state().position, config)
    if plan is None:
        return "no_ik"
    plan = replace(plan, entry_q=plan_entry(ik, T_base_tcp, plan, config))  # as the policies execute
    if not ArmCollisionChecker(sim).free(plan.to_pregrasp_q):
        return "pregrasp_collision"
    before = {n: sim.object_pose(n)[0][2] for n in sim.object_body_ids}
    try:
        width = execute_grasp(robot, plan, 0.08, config)
    except GraspMotionError:
        return "motion_refused"
    held = [n for n in sim.object_body_ids if (target is None or n == target) and sim.held_by_fingers(n)
            and sim.object_pose(n)[0][2] - before[n] > 0.5 * config.lift_height]
    return "succeeded" if held and width > config.min_width else "failed"


def scene_rows(scene_id: int, config: DatagenConfig, models: list, grasps: int,
               rng: np.random.Generator, perturbation: Perturbation | None = None) -> Iterator[dict]:
    """One row per sampled labelled grasp of scene ``scene_id``: its label, datagen outcome
    and the arm's outcome, the arm executing the grasp at its pose or, with ``perturbation``,
    at a fresh perturbation of it (as a detector's pose errs)."""
    result = generate_scene(scene_id, config, models)
    scene, _ = draw_scene(scene_id, config, models)
    picks = rng.choice(len(result.labels), size=min(grasps, len(result.labels)), replace=False)
    grasp_config = GraspExecutionConfig(physics=config.physics)
    sim = Simulation(scene, {m.name: m for m in models}, physics=config.physics)
    robot = SimRobot(sim)
    ik = robot_only_ik()  # the episodes' planner
    rest = np.empty(mujoco.mj_stateSize(sim.model, _STATE))
    mujoco.mj_getState(sim.model, sim.data, rest, _STATE)
    T_base_task = make_pose(np.eye(3), WORKSPACE.lower)
    try:
        for k in sorted(picks.tolist()):
            R = Rotation.from_quat(result.quaternions[k]).as_matrix()
            T = T_base_task @ make_pose(R, result.positions[k].astype(float))
            if perturbation is not None:
                T = perturbation.apply(T, rng)
            mujoco.mj_setState(sim.model, sim.data, rest, _STATE)
            mujoco.mj_forward(sim.model, sim.data)
            yield {"scene_id": scene_id, "grasp": k, "label": int(result.labels[k]),
                   "datagen": Outcome(result.outcomes[k]).name.lower(),
                   "arm": arm_outcome(sim, robot, ik, T, grasp_config)}
    finally:
        robot.camera.close()


def run_agreement(config: DatagenConfig, scenes: int, grasps: int, out: Path, seed: int = 0,
                  perturbation: Perturbation | None = None) -> list[dict]:
    """Rows of scenes ``0 .. scenes - 1`` in ``out`` (JSON lines, resumed by scene), all returned."""
    if scenes < 1 or grasps < 1:
        raise ConfigError(f"scenes and grasps must be >= 1, got {scenes} and {grasps}")
    models = load_object_set(config.objects)
    rows = [json.loads(line) for line in out.read_text().splitlines()] if out.exists() else []
    done = {r["scene_id"] for r in rows}
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "a") as f:
        for i in range(scenes):
            if i in done:
                continue
            rng = np.random.default_rng([seed, i])
            scene_rows_i = list(scene_rows(i, config, models, grasps, rng, perturbation))  # a scene lands whole
            for row in scene_rows_i:
                f.write(json.dumps(row) + "\n")
            f.flush()
            rows += scene_rows_i
    return rows


def agreement_summary(rows: list[dict]) -> dict:
    """Agreement of label and arm outcome on the grasps the arm could execute, with the
    confusion counts and the grasps it could not; ``first_trial_agreement`` is the same for the
    label datagen's first trial alone would give (a fragile success counted positive), and
    ``arm_success_by_datagen_outcome`` the arm's successes / executions per datagen outcome."""
    executed = [r for r in rows if r["arm"] in ("succeeded", "failed")]
    count = {f"label_{a}_arm_{b}": sum(r["label"] == (a == "positive") and (r["arm"] == "succeeded") == (b == "success")
                                          for r in executed)
             for a in ("positive", "negative") for b in ("success", "failure")}
    agree = count["label_positive_arm_success"] + count["label_negative_arm_failure"]
    first = sum((r["datagen"] in ("success", "fragile")) == (r["arm"] == "succeeded") for r in executed)
    outcomes = sorted({r["datagen"] for r in executed})
    by_outcome = {o: f"{sum(r['arm'] == 'succeeded' for r in executed if r['datagen'] == o)} / "
                     f"{sum(r['datagen'] == o for r in executed)}" for o in outcomes}
    unplanned = {why: sum(r["arm"] == why for r in rows) for why in ("no_ik", "pregrasp_collision", "motion_refused")}
    return {"grasps": len(rows), "executed": len(executed), "no_motion_plan": unplanned,
            "agreement": agree / len(executed) if executed else float("nan"), **count,
            "first_trial_agreement": first / len(executed) if executed else float("nan"),
            "arm_success_by_datagen_outcome": by_outcome,
            "arm_success_share": sum(r["arm"] == "succeeded" for r in executed) / max(1, len(executed)),
            "label_positive_share": sum(r["label"] for r in executed) / max(1, len(executed))}
