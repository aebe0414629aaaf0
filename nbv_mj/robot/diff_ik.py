"""Differential IK with mink: a camera twist in, joint velocities out.

The QP tracks the twist of the camera frame (expressed through the TCP site, which is rigidly
attached to the camera) while mink's limits keep joint positions and velocities inside Franka's
ranges and keep the arm's collision geoms off the table and the scene objects. Every degree of
freedom that is not an arm joint (fingers, free-floating objects) is frozen.

Standing still is feasible in every state the simulator can reach, so the QP always has a
solution: the position limits cover only the arm joints (mink's ``ConfigurationLimit`` also
bounds the frozen fingers, and a finger pushed 1 um past its range by its actuator asked for a
negative step that the freezing forbids: trial 291 of ``--seed 77``), and a joint already at or
past a bound may stay there. If the solver still finds nothing, the tick holds still (zero joint
velocity) rather than taking a damped least-squares step: that step would ignore exactly the
limits and collision constraints the QP could not meet, while standing still violates none of
them, and the episode's stall check turns a camera that stays held into a dropped view.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class DiffIKConfig:
    """Settings of the velocity-level QP."""

    solver: str = "daqp"
    damping: float = 1e-4
    posture_cost: float = 1e-4
    collision_margin: float = 0.01
    collision_detection_distance: float = 0.05
    limit_gain: float = 0.95  # share of the distance to a joint bound one step may cover (mink's default)


class ArmPositionLimit(mink.Limit):
    """Joint position bounds on the arm's degrees of freedom only, feasible at zero velocity.

    A step may cover ``gain`` of the distance to each bound; a joint at or past a bound gets a
    zero-width allowance towards it instead of a negative one, so standing still always meets
    the limit.
    """

    def __init__(self, model: mujoco.MjModel, arm_joints: list[str], gain: float) -> None:
        ids = [model.joint(j).id for j in arm_joints]
        self.qpos_ids = model.jnt_qposadr[ids]
        self.lower, self.upper = model.jnt_range[ids, 0], model.jnt_range[ids, 1]
        selection = np.eye(model.nv)[model.jnt_dofadr[ids]]
        self.G = np.vstack([selection, -selection])
        self.gain = gain

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        q = configuration.q[self.qpos_ids]
        h = self.gain * np.concatenate([self.upper - q, q - self.lower])
        return mink.Constraint(G=self.G, h=np.maximum(h, 0.0))


def twist_of_site(twist_cam: np.ndarray, p_cam: np.ndarray, p_site: np.ndarray) -> np.ndarray:
    """Re-express a base-frame twist of the camera origin at another point of the same rigid
    body."""
    v, w = np.asarray(twist_cam[:3]), np.asarray(twist_cam[3:])
    return np.concatenate([v + np.cross(w, p_site - p_cam), w])


class DifferentialIK:
    """Turn a desired site twist into arm joint velocities that respect limits and avoid contact."""

    def __init__(self, model: mujoco.MjModel, site: str, arm_joints: list[str],
                 velocity_limits: npt.ArrayLike, home_q: npt.ArrayLike,
                 robot_geoms: list[int] | None = None, obstacle_geoms: list[int] | None = None,
                 config: DiffIKConfig = DiffIKConfig()) -> None:
        self.model = model
        self.site = site
        self.config = config
        self.configuration = mink.Configuration(model)
        self.arm_dofs = np.array([model.jnt_dofadr[model.joint(j).id] for j in arm_joints])
        self.arm_qpos = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0)
        self.posture = mink.PostureTask(model, cost=config.posture_cost)
        self._home_q = np.asarray(home_q, dtype=np.float64)
        self.limits: list[mink.Limit] = [
            ArmPositionLimit(model, arm_joints, config.limit_gain),
            mink.VelocityLimit(model, dict(zip(arm_joints,
                                               np.asarray(velocity_limits, dtype=np.float64)))),
        ]
        if robot_geoms and obstacle_geoms:
            self.limits.append(mink.CollisionAvoidanceLimit(
                model, [(robot_geoms, obstacle_geoms)],
                minimum_distance_from_collisions=config.collision_margin,
                collision_detection_distance=config.collision_detection_distance))
        frozen = [i for i in range(model.nv) if i not in set(self.arm_dofs.tolist())]
        self.constraints = [mink.DofFreezingTask(model, dof_indices=frozen)] if frozen else []
        self.infeasible_ticks = 0  # ticks held still because the QP found no solution

    def joint_velocities(self, qpos: npt.ArrayLike, twist_site: npt.ArrayLike,
                         dt: float) -> np.ndarray:
        """Arm joint velocities (7,) that move ``site`` with ``twist_site`` (base frame) over
        ``dt``; zeros when the QP has no solution (see the module docstring)."""
        self.configuration.update(np.asarray(qpos, dtype=np.float64))
        T = self.configuration.get_transform_frame_to_world(self.site, "site").as_matrix()
        twist = np.asarray(twist_site, dtype=np.float64)
        target = np.eye(4)
        target[:3, 3] = T[:3, 3] + twist[:3] * dt
        target[:3, :3] = _rotvec_to_matrix(twist[3:] * dt) @ T[:3, :3]
        self.task.set_target(mink.SE3.from_matrix(target))
        q_post = self.configuration.q.copy()
        q_post[self.arm_qpos] = self._home_q
        self.posture.set_target(q_post)
        try:
            v = mink.solve_ik(self.configuration, [self.task, self.posture], dt, self.config.solver,
                              damping=self.config.damping, limits=self.limits,
                              constraints=self.constraints)
        except mink.NoSolutionFound:
            self.infeasible_ticks += 1
            return np.zeros(len(self.arm_dofs))
        return v[self.arm_dofs]


def _rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
