"""The anatomy of a failed grasp: why a grasp the policy chose on the target did not lift it.

A trial is rerun as ``run`` poses it (:func:`~nbv_mj.experiments.trial.run_posed_trial`) with a
:class:`GraspObserver`. When the policy decides to grasp, the observer runs the data
generation's label trial (:class:`~nbv_mj.training.grasp_trial.GraspWorld`, the free hand) at
the same pose in the scene as it stands then: what a label of that grasp would say, and which
object it held. While the arm executes the grasp, the observer records after each motion step
(:data:`~nbv_mj.robot.grasp_execution.GRASP_STEPS`) every object's height, the servos' largest
lag behind their set-points, the robot's contacts, the opening and which objects touch both
fingers. :func:`failure_class` names what went wrong from these. A diagnostic: nothing in the
policy or the world changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nbv_mj.experiments.protocol import AcceptanceCounter
from nbv_mj.experiments.trial import run_posed_trial
from nbv_mj.grasping.detection import VGN
from nbv_mj.physics import PhysicsConfig
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import EpisodeObserver, EpisodeResult
from nbv_mj.policies.policy import Decision, SearchStart
from nbv_mj.robot import panda
from nbv_mj.robot.interface import DepthFrame, Robot
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.robot import MAX_SETPOINT_LEAD
from nbv_mj.training.grasp_trial import GraspWorld, TrialConfig

KNOCKED = 0.01  # m: a target this much lower after a step was knocked


@dataclass
class GraspObserver(EpisodeObserver):
    """Records the label trial of the chosen grasp and the state after each grasp step."""

    models: dict
    physics: PhysicsConfig = PhysicsConfig()  # the run's: its header's physics is this checkout's
    trial_config: TrialConfig = TrialConfig()
    robot: Robot | None = None
    label: dict | None = None
    grasp: dict | None = None
    steps: dict[str, dict] = field(default_factory=dict)
    start_heights: dict[str, float] = field(default_factory=dict)

    def started(self, robot: Robot, start: SearchStart) -> None:
        self.robot = robot

    def updated(self, frame: DepthFrame, decision: Decision) -> None:
        if decision.action != "grasp":
            return
        sim = self.robot.sim
        T = decision.grasp.T_base_tcp
        world = GraspWorld(sim.settled_scene(), self.models, self.trial_config, physics=self.physics)
        verdict = world.trial(T)
        held = world.held_object()
        self.label = {"outcome": verdict.outcome.name.lower(), "width": round(verdict.width, 4),
                      "held": world.object_names[held] if held >= 0 else None}
        self.grasp = {"quality": round(float(decision.grasp.quality), 4), "width": round(float(decision.grasp.width), 4),
                      "position": np.round(T[:3, 3], 4).tolist(), "approach": np.round(T[:3, 2], 3).tolist()}
        self.start_heights = self._heights()

    def grasp_step(self, step: str) -> None:
        sim, m, d = self.robot.sim, self.robot.model, self.robot.data
        arm = panda.arm_qpos_ids(m)
        actuators = [m.actuator(a).id for a in panda.ARM_ACTUATORS]
        lag = np.abs(d.ctrl[actuators] - d.qpos[arm])
        robot_geoms = set(sim.robot_geoms.tolist())
        contacts = set()
        for c in d.contact[:d.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist < 0.0 and (g1 in robot_geoms) != (g2 in robot_geoms):
                ours, other = (g1, g2) if g1 in robot_geoms else (g2, g1)
                contacts.add(f"{m.body(m.geom_bodyid[ours]).name}/{m.body(m.geom_bodyid[other]).name}")
        self.steps[step] = {"heights": self._heights(), "lag": round(float(lag.max()), 4),
                            "lag_joint": int(lag.argmax()) + 1, "contacts": sorted(contacts),
                            "width": round(panda.gripper_width(m, d), 4),
                            "between_fingers": [n for n in sim.object_body_ids if sim.held_by_fingers(n)]}

    def _heights(self) -> dict[str, float]:
        sim = self.robot.sim
        return {name: round(float(sim.object_pose(name)[0][2]), 4) for name in sim.object_body_ids}


def failure_class(row: dict) -> str:
    """What went wrong in a failed grasp, from a :func:`anatomy` row: the first step whose servos
    lag more than the sim robot's blocked-motion bound (the arm jammed, against the table if the
    robot touches it then), else the first step after which the target stood ``KNOCKED`` lower,
    else what the closed fingers held."""
    steps, target = row["steps"], row["target"]
    for step, s in steps.items():
        if s["lag"] > MAX_SETPOINT_LEAD:
            against = "table" if any(c.endswith("/table") for c in s["contacts"]) else "object"
            return f"arm jammed ({step}, {against})"
    start = row["start_heights"][target]
    for step in ("pre-grasp", "approach", "close"):
        if step in steps and start - steps[step]["heights"][target] > KNOCKED:
            return f"target knocked ({step})"
    closed = steps["close"]["between_fingers"]
    if target in closed:
        lifted = steps["lift"]["heights"][target] - start
        return "target lifted, not between both fingers" if lifted > KNOCKED else "target dropped in the lift"
    return "fingers closed on another object" if closed else "fingers closed on nothing"


def label_verdict(row: dict) -> str:
    """The label trial's verdict on the executed grasp: on the target, on another object, or a failure."""
    label = row["label"]
    if label["outcome"] != "success":
        return "label: failure"
    return "label: success on the target" if label["held"] == row["target"] else "label: success on another object"


def anatomy(seed: int, protocol: str, policy: str, config: PolicyConfig, vgn: VGN, objects: str) -> dict:
    """Rerun the packed trial of ``seed`` and record its grasp (a row of the grasp anatomy)."""
    obs = GraspObserver({m.name: m for m in load_object_set(objects)})
    posed = run_posed_trial(protocol, "packed", objects, seed, policy, config, vgn, AcceptanceCounter(), obs)
    result: EpisodeResult = posed.result
    return {"seed": seed, "policy": policy, "target": result.target, "outcome": result.outcome,
            "reason": result.reason, "grasp": obs.grasp, "label": obs.label, "start_heights": obs.start_heights,
            "steps": obs.steps}

