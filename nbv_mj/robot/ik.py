"""Pose inverse kinematics with mink: a pose in, a joint configuration or a clear "unreachable" out.

Each solve runs damped Gauss-Newton steps from a seed until the frame is within tolerance, and
retries from the home posture if the seed's basin fails. A step is one QP of ``mink.build_ik``
(a frame task with Levenberg-Marquardt damping, a small posture task, and the configuration
limit) with a unit time step: where its unconstrained minimum keeps within the limits, as most
do, that minimum is the step; else daqp solves it, as ``mink.solve_ik`` would. It works on a robot-only model, so it never
disturbs the simulation state. ``bench/bench_control.py`` times it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import numpy.typing as npt
import qpsolvers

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
    stall_window: int = 4  # iterations over which the error must shrink ...
    stall_progress: float = 0.02  # ... by at least this fraction, or the solve stops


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
        self.config = config
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise InputError(f"site {site!r} is not in the IK model; pass one of its sites")
        joints = [model.joint(j).id for j in arm_joints]
        self.qpos_ids = model.jnt_qposadr[joints]
        self.home_q = np.asarray(home_q, dtype=np.float64)
        self._lower = model.jnt_range[joints, 0] + config.limit_margin
        self._upper = model.jnt_range[joints, 1] - config.limit_margin
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=config.orientation_weight,
                                   lm_damping=config.damping)
        self.posture = mink.PostureTask(model, cost=config.posture_cost)
        self.limits = [mink.ConfigurationLimit(model, min_distance_from_limits=config.limit_margin)]
        self._tasks = [self.task, self.posture]
        # The joints the IK does not solve for (the fingers) rest mid-range: at a limit they
        # would make every step's limit constraint active, and a QP without one active is
        # solved by one linear solve (:meth:`_step`). The site does not move with them.
        self._q = self.configuration.q.copy()
        scalar = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        others = [j for j in range(model.njnt)
                  if j not in joints and model.jnt_limited[j] and int(model.jnt_type[j]) in scalar]
        self._q[model.jnt_qposadr[others]] = model.jnt_range[others].mean(axis=1)
        self._fk = mujoco.MjData(model)  # forward kinematics' own state
        self._fk.qpos[:] = self._q

    def solve(self, T_base_site: npt.ArrayLike, seed: npt.ArrayLike | None = None) -> IKResult:
        """Solve from ``seed`` (default: home), then from home if that fails."""
        T = check_rigid(T_base_site, "IK target pose")
        if seed is None:
            return self.solve_checked(T, None)
        s = np.asarray(seed, dtype=np.float64)
        if s.shape != self.home_q.shape or not np.all(np.isfinite(s)):
            raise InputError(f"IK seed must be {self.home_q.size} finite joint angles, got {s.tolist()}")
        return self.solve_checked(T, s)

    def solve_checked(self, T_base_site: np.ndarray, seed: np.ndarray | None = None) -> IKResult:
        """:meth:`solve` without its input checks, for a pose and seed its caller already knows
        to be valid: a float64 rigid 4x4 and 7 finite joint angles (e.g. the poses of a grasp
        motion, built from a checked grasp pose, each seeded by an IK solution). A grasp's plan
        takes six solves per update, and the checks cost a tenth of one."""
        self.task.set_target(mink.SE3.from_matrix(T_base_site))
        seeds = [self.home_q]
        # np.allclose's test (rtol 1e-5, atol 1e-8) without its overhead, a tenth of a
        # solve that needs no step
        if seed is not None and np.any(np.abs(seed - self.home_q) > 1e-8 + 1e-5 * np.abs(self.home_q)):
            seeds.insert(0, seed)
        best: IKResult | None = None
        for s in seeds:
            result = self._solve_from(np.clip(s, self._lower, self._upper))
            if result.reachable:
                return result
            if best is None or result.position_error < best.position_error:
                best = result
        assert best is not None
        return best

    def forward(self, q: npt.ArrayLike) -> np.ndarray:
        """Base-frame 4x4 pose of the site at arm joints ``q`` (forward kinematics)."""
        return self.forward_batch(np.asarray(q, dtype=np.float64)[None])[0]

    def forward_batch(self, qs: npt.ArrayLike) -> np.ndarray:
        """(K, 4, 4) base-frame poses of the site at each row of arm joints ``qs`` (K, 7).

        MuJoCo's kinematics alone, on a data of its own (the IK's state is left alone): the
        site's rotation matrix as MuJoCo computes it, without mink's Jacobian pass and
        quaternion round trip (which differ from it by ~1e-15), at half the cost per pose.
        """
        qs = np.asarray(qs, dtype=np.float64)
        poses = np.zeros((len(qs), 4, 4))
        poses[:, 3, 3] = 1.0
        qpos = self._fk.qpos
        for pose, q in zip(poses, qs):
            qpos[self.qpos_ids] = q
            mujoco.mj_kinematics(self.model, self._fk)
            pose[:3, :3] = self._fk.site_xmat[self.site_id].reshape(3, 3)
            pose[:3, 3] = self._fk.site_xpos[self.site_id]
        return poses

    def _step(self) -> np.ndarray:
        """One Gauss-Newton step: mink's QP for the frame and posture tasks under the joint
        limits. Where its unconstrained minimum keeps within the limits, that minimum is the QP's
        solution, found by one 9x9 solve instead of daqp's active-set iterations."""
        problem = mink.build_ik(self.configuration, self._tasks, 1.0, damping=self.config.damping,
                                limits=self.limits)
        step = np.linalg.solve(problem.P, -problem.q)
        if problem.G is None or np.all(problem.G @ step <= problem.h):
            return step
        result = qpsolvers.solve_problem(problem, solver="daqp")
        if not result.found:
            raise mink.NoSolutionFound("daqp")
        return result.x

    def _solve_from(self, seed: np.ndarray) -> IKResult:
        cfg = self.config
        q = self._q.copy()
        q[self.qpos_ids] = seed
        self.configuration.update(q)
        self.posture.set_target(q)
        pos_err = rot_err = np.inf
        history: list[float] = []
        for it in range(cfg.max_iterations + 1):
            err = self.task.compute_error(self.configuration)
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance:
                return IKResult(self.configuration.q[self.qpos_ids].copy(), True, pos_err, rot_err, it)
            history.append(pos_err + rot_err)
            # Stalled (e.g. a target out of reach, pressed against the joint limits): give up
            # early, since grasp selection may try many unreachable poses per update.
            stalled = len(history) > cfg.stall_window and history[-1] > (1 - cfg.stall_progress) * history[
                -1 - cfg.stall_window]
            if it == cfg.max_iterations or stalled:
                break
            self.configuration.integrate_inplace(self._step(), 1.0)
        q_arm = np.clip(self.configuration.q[self.qpos_ids], self._lower, self._upper)
        return IKResult(q_arm, False, pos_err, rot_err, it)
