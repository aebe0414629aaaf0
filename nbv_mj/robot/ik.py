"""Pose inverse kinematics: a pose in, a joint configuration or a clear "unreachable" out.

Each solve runs damped Gauss-Newton steps from a seed until the frame is within tolerance, and
retries from the home posture if the seed's basin fails. A step is the small box-constrained QP

    min_dq  |J dq - e|_W^2 + (damping |e|^2 + posture) |dq|^2   s.t.  q + dq within the limits

(mink's frame task with Levenberg-Marquardt damping and its configuration limit; a small step
penalty stands in for the posture task), solved by daqp. It
is built directly from MuJoCo's site Jacobian instead of through ``mink.solve_ik``: the policy
checks 16 views and dozens of grasps per update, and skipping mink's per-step task and limit
assembly makes a solve 2-3x faster (``bench/bench_control.py`` times both). The solver works
on a robot-only model, so it never disturbs the simulation state.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import mujoco
import numpy as np
import numpy.typing as npt

from nbv_mj.errors import InputError
from nbv_mj.geometry import check_rigid


@dataclass(frozen=True)
class IKConfig:
    """Tolerances and step settings; 1 mm and ~0.6 degrees suffice for views and grasps."""

    max_iterations: int = 40
    position_tolerance: float = 1e-3  # m
    orientation_tolerance: float = 1e-2  # rad
    damping: float = 1e-3  # Levenberg-Marquardt damping, scaled by the squared error
    posture_cost: float = 1e-3  # keeps steps small in the redundant direction
    orientation_weight: float = 0.5  # weight of rad against m in the step's least squares
    limit_margin: float = 0.01  # rad kept clear of every joint limit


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

    def __init__(self, model: mujoco.MjModel, site: str, arm_joints: list[str],
                 home_q: npt.ArrayLike, config: IKConfig = IKConfig()) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.config = config
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise InputError(f"site {site!r} is not in the IK model; pass one of its sites")
        joints = [model.joint(j).id for j in arm_joints]
        self.qpos_ids = model.jnt_qposadr[joints]
        self.dof_ids = model.jnt_dofadr[joints]
        self.home_q = np.asarray(home_q, dtype=np.float64)
        self._lower = model.jnt_range[joints, 0] + config.limit_margin
        self._upper = model.jnt_range[joints, 1] - config.limit_margin
        n = len(joints)
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._no_rows, self._sense = np.zeros((0, n)), np.zeros(n, dtype=np.int32)
        self._w = np.sqrt(config.orientation_weight)
        self._eye = np.eye(n)
        self._quat, self._quat_inv, self._quat_err = np.zeros(4), np.zeros(4), np.zeros(4)
        self._target_quat, self._rot_err = np.zeros(4), np.zeros(3)

    def solve(self, T_base_site: npt.ArrayLike, seed: npt.ArrayLike | None = None) -> IKResult:
        """Solve from ``seed`` (default: home), then from home if that fails."""
        T = check_rigid(T_base_site, "IK target pose")
        mujoco.mju_mat2Quat(self._target_quat, np.ascontiguousarray(T[:3, :3]).ravel())
        seeds = [self.home_q]
        if seed is not None:
            s = np.asarray(seed, dtype=np.float64)
            if s.shape != self.home_q.shape or not np.all(np.isfinite(s)):
                raise InputError(f"IK seed must be {self.home_q.size} finite joint angles, "
                                 f"got {s.tolist()}")
            if not np.allclose(s, self.home_q):
                seeds.insert(0, s)
        best: IKResult | None = None
        for s in seeds:
            result = self._solve_from(T[:3, 3], np.clip(s, self._lower, self._upper))
            if result.reachable:
                return result
            if best is None or result.position_error < best.position_error:
                best = result
        assert best is not None
        return best

    def _solve_from(self, position: np.ndarray, q: np.ndarray) -> IKResult:
        cfg = self.config
        for it in range(cfg.max_iterations + 1):
            e = self._error(position, q)
            pos_err, rot_err = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])) / self._w
            if pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance:
                return IKResult(q, True, pos_err, rot_err, it)
            if it == cfg.max_iterations:
                break
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            J = np.vstack([self._jacp[:, self.dof_ids], self._w * self._jacr[:, self.dof_ids]])
            H = J.T @ J + (cfg.damping * float(e @ e) + cfg.posture_cost) * self._eye
            dq, _, flag, _ = daqp.solve(H, -J.T @ e, self._no_rows, self._upper - q,
                                        self._lower - q, self._sense)
            if flag < 1:  # cannot happen for a positive-definite box QP; stop rather than guess
                break
            q = np.clip(q + dq, self._lower, self._upper)
        return IKResult(q, False, pos_err, rot_err, it)

    def _error(self, position: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Weighted 6-D error [dp, w * dtheta] (base frame) of the site at ``q``; updates the
        kinematics of the IK data."""
        m, d = self.model, self.data
        d.qpos[self.qpos_ids] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # the site Jacobian needs the com-based motion dofs
        mujoco.mju_mat2Quat(self._quat, d.site_xmat[self.site_id])
        mujoco.mju_negQuat(self._quat_inv, self._quat)
        mujoco.mju_mulQuat(self._quat_err, self._target_quat, self._quat_inv)
        mujoco.mju_quat2Vel(self._rot_err, self._quat_err, 1.0)  # rotation vector, shortest way
        return np.concatenate([position - d.site_xpos[self.site_id], self._w * self._rot_err])
