"""Pose inverse kinematics with mink: a pose in, a joint configuration or a clear "unreachable" out.

Each solve runs damped Gauss-Newton steps (one mink QP per step, solved by daqp) from a seed
until the frame is within tolerance, and retries from the home posture if the seed's basin
fails. It works on a robot-only model, so it never disturbs the simulation state.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import numpy.typing as npt

from nbv_mj.geometry import check_rigid, rotation_angle


@dataclass(frozen=True)
class IKConfig:
    """Tolerances and solver settings; 1 mm and ~0.6 degrees suffice for views and grasps."""

    max_iterations: int = 40
    position_tolerance: float = 1e-3
    orientation_tolerance: float = 1e-2
    damping: float = 1e-3
    posture_cost: float = 1e-3
    solver: str = "daqp"
    limit_margin: float = 0.01


@dataclass(frozen=True)
class IKResult:
    """Outcome of one pose IK solve; ``q`` holds the 7 arm joints (also when not reachable)."""

    q: np.ndarray
    reachable: bool
    position_error: float
    orientation_error: float
    iterations: int


class PoseIK:
    """Solve for arm joints that put a site of the robot model at a given base-frame pose."""

    def __init__(self, model: mujoco.MjModel, site: str, arm_joints: list[str], home_q: npt.ArrayLike,
                 config: IKConfig = IKConfig()) -> None:
        self.model = model
        self.config = config
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"site {site!r} not in the IK model")
        self.qpos_ids = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
        self.home_q = np.asarray(home_q, dtype=np.float64)
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=0.5,
                                   lm_damping=config.damping)
        self.posture = mink.PostureTask(model, cost=config.posture_cost)
        self.limits = [mink.ConfigurationLimit(model, min_distance_from_limits=config.limit_margin)]
        self._q_full = self.configuration.q.copy()
        self._lower = model.jnt_range[[model.joint(j).id for j in arm_joints], 0]
        self._upper = model.jnt_range[[model.joint(j).id for j in arm_joints], 1]

    def solve(self, T_base_site: npt.ArrayLike, seed: npt.ArrayLike | None = None) -> IKResult:
        """Solve from ``seed`` (default: home), then from home if that fails."""
        T = check_rigid(T_base_site, "IK target pose")
        self.task.set_target(mink.SE3.from_matrix(T))
        seeds = [self.home_q] if seed is None else [np.asarray(seed, dtype=np.float64), self.home_q]
        best: IKResult | None = None
        for s in seeds:
            result = self._solve_from(T, np.clip(s, self._lower, self._upper))
            if result.reachable:
                return result
            if best is None or result.position_error < best.position_error:
                best = result
        assert best is not None
        return best

    def _solve_from(self, T: np.ndarray, seed: np.ndarray) -> IKResult:
        cfg = self.config
        q = self._q_full.copy()
        q[self.qpos_ids] = seed
        self.configuration.update(q)
        self.posture.set_target(q)
        it = 0
        for it in range(1, cfg.max_iterations + 1):
            v = mink.solve_ik(self.configuration, [self.task, self.posture], 1.0, cfg.solver,
                              damping=cfg.damping, limits=self.limits)
            self.configuration.integrate_inplace(v, 1.0)
            pos_err, rot_err = self._errors(T)
            if pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance:
                break
        pos_err, rot_err = self._errors(T)
        q_arm = self.configuration.q[self.qpos_ids].copy()
        within = bool(np.all(q_arm >= self._lower - 1e-6) and np.all(q_arm <= self._upper + 1e-6))
        ok = within and pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance
        return IKResult(q_arm, ok, pos_err, rot_err, it)

    def _errors(self, T: np.ndarray) -> tuple[float, float]:
        data = self.configuration.data
        pos = data.site_xpos[self.site_id]
        R = data.site_xmat[self.site_id].reshape(3, 3)
        return float(np.linalg.norm(pos - T[:3, 3])), rotation_angle(R, T[:3, :3])
