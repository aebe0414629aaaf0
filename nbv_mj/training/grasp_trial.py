"""One self-supervised grasp trial with the free-floating Franka Hand, as VGN labels its data.

A :class:`GraspWorld` is one scene compiled once in the free-hand world
(:func:`nbv_mj.sim.world.free_hand_spec`), with a snapshot of its rest state. Every trial
(:meth:`GraspWorld.trial`) restores that snapshot, so trials never see each other, and runs:

1. **Pre-grasp and approach**, as the arm approaches (:mod:`nbv_mj.robot.grasp_execution`).
   The open hand at the pre-grasp, ``pregrasp_offset`` behind the grasp, must not sink deeper
   than ``pregrasp_depth`` into anything (``collision``), the tolerance of the arm's pre-grasp
   check. Then the approach is swept kinematically: the open hand is placed at poses from the
   pre-grasp to the grasp, no further apart than its shortest geom along the approach axis, so
   the samples cover the swept volume. The objects are at rest, so a contact-free sweep is
   exactly an approach without contact, and the hand is put at the grasp. A sweep that
   touches something is run under physics instead: the hand's target moves from the
   pre-grasp to the grasp in ``approach_time`` on a minimum-jerk profile, and the hand pushes
   what it meets, as the arm's position-controlled approach does. VGN's data generation fails
   any contact; the arm lifted 35 of 119 such grasps, and with this approach the label agrees
   with the arm on 93.5 % of 572 grasps, against 89.9 % (docs/results/labels/README.md).
2. **Close**: the fingers first advance kinematically to just short of the nearest obstacle
   (conservative advancement on the distances MuJoCo reports within a geom margin), which skips
   the free travel that would otherwise cost most of the physics steps and changes nothing but
   the fingers' speed at first touch; then the force-limited gripper squeezes with the grasp
   force under physics until the fingers stop. A width at or below ``min_width`` is ``empty``.
3. **Lift**: the hand's mocap target rises the physics' ``lift_height`` on its lift profile
   (:meth:`~nbv_mj.physics.PhysicsConfig.lift_steps`, as the arm lifts, straight up) and holds
   for its ``hold_time``; the hand follows through its weld. Fingers that close on nothing
   during the lift end the trial there (``slipped``): under the squeeze they stay closed.

The squeeze and the lift run with MuJoCo's island sleeping on: objects at rest away from the
hand skip their physics until an awake body touches them. Every trial wakes all first, so no
trial depends on another, and the world's options are left as compiled.

Success: after the lift one object touches both fingers, rose with the hand, and the opening
is above ``min_width``. The label's width is that final opening.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import IntEnum

import mujoco
import numpy as np
import numpy.typing as npt

from nbv_mj.errors import InputError
from nbv_mj.geometry import Intrinsics, make_pose
from nbv_mj.physics import PhysicsConfig, minimum_jerk
from nbv_mj.robot import panda
from nbv_mj.sim.objects import ObjectModel, add_object
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.world import (
    HAND_FREE_JOINT,
    HAND_TARGET_BODY,
    SpecHook,
    compile_world,
    free_hand_spec,
)

# Where the hand waits between trials: far above the scene, beyond every camera's far plane
# (cameras look down at the workspace), so renders of the scene never show it.
PARK_POSITION = (0.0, 0.0, 5.0)

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
# MuJoCo's island sleeping: resting objects far from the hand skip the physics of the squeeze
# and lift (their trees wake on contact with an awake one). The free hand carries an actuator,
# so it never sleeps. Datagen's labels measured identical (docs/results/labels/README.md).
_SLEEP = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
_AWAKE = -(1 + mujoco.mjMINAWAKE)  # a tree's sleep countdown, fully awake
_T_TCP_HAND = np.linalg.inv(panda.T_HAND_TCP)


class Outcome(IntEnum):
    """How a trial ended; only ``SUCCESS`` is a positive label."""

    SUCCESS = 0
    COLLISION = 1  # the open hand sinks into something at the pre-grasp
    EMPTY = 2  # nothing between the fingers: they could close fully without touching anything
    SLIPPED = 3  # held after the squeeze, but not carried up by the lift
    SQUEEZED = 4  # touched, but the squeeze pushed it out: no object held between the fingers
    FRAGILE = 5  # held, but not in most perturbed re-trials (nbv_mj.training.robust_labels)


@dataclass(frozen=True)
class TrialConfig:
    """Grasp trial parameters; the grasp force, the lift and the timestep are the world's
    :class:`~nbv_mj.physics.PhysicsConfig`, shared with the arm's grasp execution.

    Attributes:
        pregrasp_offset: Pre-grasp distance behind the grasp along the approach axis, m.
        pregrasp_depth: Deepest penetration of the open hand at the pre-grasp that still
            counts as free, m: the arm's pre-grasp check
            (:class:`~nbv_mj.sim.simulation.ArmCollisionChecker`) allows 1 mm.
        approach_step: Largest spacing of the kinematic approach samples, m; must not exceed
            the hand's shortest geom along its approach axis (the 18.5 mm fingertip pads).
        approach_time: Duration of an approach run under physics, s: the arm's 6 cm approach
            at its 0.2 speed scale takes 0.80 / 1.16 / 1.90 s (5th / 50th / 95th percentile
            of 53 reachable grasps, ruckig timing).
        close_time: Longest squeeze under physics, s.
        settle_speed: Finger speed (m/s) below which the squeeze counts as finished.
        min_width: Openings at or below this mean nothing is held, m.
        finger_clearance: Gap left by the kinematic pre-close before physics takes over, m.
        settle_time: Longest re-settling of the scene in the free-hand world, s.
    """

    pregrasp_offset: float = 0.06
    pregrasp_depth: float = 0.001
    approach_step: float = 0.01
    approach_time: float = 1.2
    close_time: float = 0.3
    settle_speed: float = 0.005
    min_width: float = 0.002
    finger_clearance: float = 0.0005
    settle_time: float = 0.5

    def __post_init__(self) -> None:
        for name in ("pregrasp_offset", "approach_step", "approach_time", "close_time", "settle_speed"):
            if not getattr(self, name) > 0:
                raise InputError(f"TrialConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.approach_step > panda.PAD_HEIGHT:
            raise InputError(f"TrialConfig.approach_step {self.approach_step} m exceeds the "
                             f"{panda.PAD_HEIGHT} m finger pads; the approach samples would leave "
                             "gaps in the swept volume")
        if not self.pregrasp_depth >= 0:
            raise InputError(f"TrialConfig.pregrasp_depth must be >= 0, got {self.pregrasp_depth}")
        if not 0 <= self.min_width < panda.MAX_WIDTH:
            raise InputError(f"TrialConfig.min_width must be in [0, {panda.MAX_WIDTH}) m, "
                             f"got {self.min_width}")


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial; ``width`` is the final opening in metres (0 unless closed)."""

    outcome: Outcome
    width: float

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.SUCCESS


def object_hook(name: str, model: ObjectModel, position, quaternion, scale: float) -> SpecHook:
    """A spec hook adding one scene object, as the arm's simulation adds it."""
    return lambda spec: add_object(spec, model, name, position, quaternion, scale)


class GraspWorld:
    """One scene compiled in the free-hand world, ready for many independent grasp trials.

    Args:
        scene: The scene; its object poses should be settled ones (a generator's output).
        models: Object models by name, covering every ``scene.objects[i].model``.
        config: Trial parameters.
        intrinsics: Intrinsics of the cameras added by ``extra_hooks`` (see ``free_hand_spec``).
        extra_hooks: More spec hooks, e.g. a free camera for rendering the scene.
        physics: The world's physics, grasp force and lift.
    """

    def __init__(self, scene: Scene, models: Mapping[str, ObjectModel],
                 config: TrialConfig = TrialConfig(), intrinsics: Intrinsics | None = None,
                 extra_hooks: Iterable[SpecHook] = (),
                 physics: PhysicsConfig = PhysicsConfig()) -> None:
        missing = sorted({o.model for o in scene.objects} - set(models))
        if missing:
            raise InputError(f"scene objects {missing} are not among the given object models")
        self.config = config
        self.physics = physics
        hooks = [object_hook(o.name, models[o.model], o.position, o.quaternion, o.scale)
                 for o in scene.objects]
        spec = free_hand_spec(intrinsics, objects=[*hooks, *extra_hooks],
                              grasp_force=physics.grasp_force, physics=physics)
        # MuJoCo sizes a multi-geom body's bounding-volume tree with the compile-time margins,
        # so the pre-close distance queries need the margin compiled in; physics runs with 0.
        self._finger_margin = panda.FINGER_MAX + 0.005  # sees every obstacle within full travel
        for geom in spec.geoms:
            if geom.parent.name in panda.FINGER_BODIES:
                geom.margin = self._finger_margin
        self.model, self.data = compile_world(spec)
        m = self.model
        self.object_names = scene.object_names()
        self.object_bodies = np.array([m.body(n).id for n in self.object_names], dtype=np.int64)
        hand = m.body(panda.HAND_BODY).id
        finger_bodies = [m.body(b).id for b in panda.FINGER_BODIES]
        colliding = (m.geom_contype | m.geom_conaffinity) > 0
        hand_bodies = [hand, *finger_bodies]
        self._is_hand = colliding & np.isin(m.geom_bodyid, hand_bodies)
        self._finger_of = np.full(m.ngeom, -1, dtype=np.int64)  # 0 / 1: left / right finger
        for k, b in enumerate(finger_bodies):
            self._finger_of[colliding & (m.geom_bodyid == b)] = k
        self._finger_geoms = np.flatnonzero(self._finger_of >= 0)
        m.geom_margin[self._finger_geoms] = 0.0
        # Kinematic checks only need hand-vs-rest contacts: a collision filter that drops the
        # (many, costly) object-object and object-table pairs. Hand geoms have contype 2,
        # conaffinity 1; giving the rest contype 0 and conaffinity 2 keeps exactly hand-vs-rest.
        self._env_geoms = np.flatnonzero(colliding & ~self._is_hand)
        self._env_bodies = np.setdiff1d(np.arange(m.nbody), hand_bodies)
        self._physics_filter = (m.geom_contype.copy(), m.geom_conaffinity.copy(),
                                m.body_contype.copy(), m.body_conaffinity.copy())
        self._free_qpos = m.joint(HAND_FREE_JOINT).qposadr[0]
        self._free_dof = m.joint(HAND_FREE_JOINT).dofadr[0]
        self._finger_qpos = np.array([m.joint(j).qposadr[0] for j in panda.FINGER_JOINTS])
        self._finger_dof = np.array([m.joint(j).dofadr[0] for j in panda.FINGER_JOINTS])
        self._mocap = m.body(HAND_TARGET_BODY).mocapid[0]
        self._gripper = m.actuator(panda.GRIPPER_ACTUATOR).id
        self._quat = np.empty(4)
        self._lift_profile = physics.lift_steps()  # the mocap target's rise at each lift step
        steps = max(1, int(np.ceil(config.approach_time / physics.timestep)))
        self._approach_profile = minimum_jerk(np.arange(1, steps + 1) / steps)  # share travelled
        self._park()
        self._settle()
        self._snapshot = np.empty(mujoco.mj_stateSize(m, _STATE))
        mujoco.mj_getState(m, self.data, self._snapshot, _STATE)
        self.rest_positions = self.data.xpos[self.object_bodies].copy()

    # ---------------------------------------------------------------- state handling

    def reset(self) -> None:
        """Back to the scene at rest with the hand parked and open (forward-computed)."""
        mujoco.mj_setState(self.model, self.data, self._snapshot, _STATE)
        mujoco.mj_forward(self.model, self.data)

    def _park(self) -> None:
        T = make_pose(np.eye(3), PARK_POSITION)
        self._place_hand(T @ panda.T_HAND_TCP, panda.MAX_WIDTH)
        self.data.ctrl[self._gripper] = panda.MAX_WIDTH
        mujoco.mj_forward(self.model, self.data)

    def _settle(self) -> None:
        """Let the objects come to rest in this world (they were settled in the arm's)."""
        m, d = self.model, self.data
        chunk = max(1, int(round(0.05 / m.opt.timestep)))
        while d.time < self.config.settle_time:
            mujoco.mj_step(m, d, nstep=chunk)
            if len(self.object_bodies) == 0 or np.abs(d.cvel[self.object_bodies]).max() < 5e-3:
                break
        d.time = 0.0

    def _place_hand(self, T_world_tcp: np.ndarray, width: float) -> None:
        """Put hand, mocap target and fingers at a pose, at rest (no forward computation)."""
        d = self.data
        self._set_hand(T_world_tcp @ _T_TCP_HAND)
        a = self._free_qpos
        d.qvel[self._free_dof:self._free_dof + 6] = 0.0
        d.mocap_pos[self._mocap] = d.qpos[a:a + 3]
        d.mocap_quat[self._mocap] = d.qpos[a + 3:a + 7]
        d.qpos[self._finger_qpos] = width / 2.0
        d.qvel[self._finger_dof] = 0.0

    def _set_hand(self, T_world_hand: np.ndarray) -> None:
        """The hand's free joint at a pose of its body frame (all the kinematic checks need)."""
        a = self._free_qpos
        self.data.qpos[a:a + 3] = T_world_hand[:3, 3]
        mujoco.mju_mat2Quat(self._quat, T_world_hand[:3, :3].ravel())
        self.data.qpos[a + 3:a + 7] = self._quat

    # ---------------------------------------------------------------- kinematic checks

    def _kinematic_filter(self, on: bool) -> None:
        """Switch the collision filter between kinematic checks (hand vs rest) and physics."""
        m = self.model
        if on:
            m.geom_contype[self._env_geoms] = 0
            m.geom_conaffinity[self._env_geoms] = 2
            m.body_contype[self._env_bodies] = 0
            m.body_conaffinity[self._env_bodies] = 2
        else:
            geom_type, geom_aff, body_type, body_aff = self._physics_filter
            m.geom_contype[:], m.geom_conaffinity[:] = geom_type, geom_aff
            m.body_contype[:], m.body_conaffinity[:] = body_type, body_aff

    def _contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(ncon, 2) geom pairs and (ncon,) distances of the current configuration."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        n = self.data.ncon
        return self.data.contact.geom[:n], self.data.contact.dist[:n]

    def _open_hand_collides_at(self, T_world_hand: np.ndarray, depth: float = 0.0) -> bool:
        """With the kinematic filter on and the fingers open: does the hand (its body frame at
        ``T_world_hand``) touch anything, or with ``depth`` > 0 sink deeper than that? The
        filter keeps only hand-vs-rest pairs, so any contact is the hand's."""
        self._set_hand(T_world_hand)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        n = self.data.ncon
        return n > 0 and (depth <= 0.0 or bool(np.any(self.data.contact.dist[:n] < -depth)))

    def free_yaws(self, T_world_tcp: npt.ArrayLike, yaws: npt.ArrayLike) -> np.ndarray:
        """Which rotations of a grasp about its approach axis leave the open hand contact-free
        at both the grasp and the pre-grasp pose (a cheap kinematic filter before a trial).

        Args:
            T_world_tcp: Grasp TCP pose; it is rotated by each yaw about its own z axis.
            yaws: (K,) angles in radians.

        Returns:
            (K,) bool.
        """
        T0 = np.asarray(T_world_tcp, dtype=np.float64)
        yaws = np.asarray(yaws, dtype=np.float64)
        c, s = np.cos(yaws), np.sin(yaws)
        grasps = np.repeat(T0[None], len(yaws), axis=0)
        grasps[:, :3, :2] = T0[:3, :2] @ np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        pregrasps = grasps.copy()
        pregrasps[:, :3, 3] -= self.config.pregrasp_offset * grasps[:, :3, 2]
        hands, pre_hands = grasps @ _T_TCP_HAND, pregrasps @ _T_TCP_HAND
        mujoco.mj_setState(self.model, self.data, self._snapshot, _STATE)
        free = np.zeros(len(yaws), dtype=bool)
        self._kinematic_filter(True)
        self.data.qpos[self._finger_qpos] = panda.MAX_WIDTH / 2.0
        try:
            for k in range(len(yaws)):
                free[k] = not (self._open_hand_collides_at(hands[k]) or self._open_hand_collides_at(pre_hands[k]))
        finally:
            self._kinematic_filter(False)
        return free

    def _pregrasp(self, T_world_tcp: np.ndarray) -> np.ndarray:
        T = T_world_tcp.copy()
        T[:3, 3] -= self.config.pregrasp_offset * T[:3, 2]
        return T

    def _free_share(self, T_world_tcp: np.ndarray) -> float:
        """Share of the approach the open hand travels from the pre-grasp without touching
        anything: 1 for a contact-free sweep, else the last contact-free sample's."""
        approach = T_world_tcp[:3, 2]
        n = int(np.ceil(self.config.pregrasp_offset / self.config.approach_step)) + 1
        T = T_world_tcp.copy()
        self.data.qpos[self._finger_qpos] = panda.MAX_WIDTH / 2.0
        shares = np.linspace(0.0, 1.0, n)
        for k, share in enumerate(shares):
            T[:3, 3] = T_world_tcp[:3, 3] - (1.0 - share) * self.config.pregrasp_offset * approach
            if self._open_hand_collides_at(T @ _T_TCP_HAND):
                return float(shares[max(0, k - 1)])
        return 1.0

    def _physical_approach(self, T_world_tcp: np.ndarray, free_share: float) -> np.ndarray:
        """Move the open hand to the grasp under physics (sleep on), its target on the
        approach's minimum-jerk profile; returns the TCP pose reached.

        The contact-free first ``free_share`` of the approach is skipped: the objects rest
        until the hand meets one, so the physics starts there, the hand moving at the
        profile's speed."""
        m, d = self.model, self.data
        profile = self._approach_profile
        k0 = int(np.searchsorted(profile, free_share))  # the first step beyond the free share
        travel = self.config.pregrasp_offset * T_world_tcp[:3, 2]
        start = self._pregrasp(T_world_tcp)
        done = profile[k0 - 1] if k0 > 0 else 0.0
        start[:3, 3] += done * travel
        self._place_hand(start, panda.MAX_WIDTH)
        d.qvel[self._free_dof:self._free_dof + 3] = (profile[k0] - done) / m.opt.timestep * travel
        d.ctrl[self._gripper] = panda.MAX_WIDTH
        origin = d.mocap_pos[self._mocap] - done * travel
        for share in profile[k0:]:
            d.mocap_pos[self._mocap] = origin + share * travel
            mujoco.mj_step(m, d)
        a = self._free_qpos
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, d.qpos[a + 3:a + 7])
        return make_pose(R.reshape(3, 3), d.qpos[a:a + 3]) @ panda.T_HAND_TCP

    def _preclose(self, T_world_tcp: np.ndarray) -> float:
        """Largest width at which the fingers are within ``finger_clearance`` of an obstacle.

        Returns 0 when the fingers can close completely without touching anything.
        """
        clearance = self.config.finger_clearance
        width = panda.MAX_WIDTH
        for _ in range(8):
            self._place_hand(T_world_tcp, width)
            geoms, dist = self._contacts()
            finger = self._finger_of[geoms].max(axis=1)  # hand-vs-rest pairs: at most one is >= 0
            travel = min([self._finger_margin, *(float(dist[finger == k].min()) for k in (0, 1)
                                                 if (finger == k).any())])
            step = travel - clearance
            if step <= 1e-4:
                break
            width = max(0.0, width - 2.0 * step)
            if width == 0.0:
                break
        return width

    # ---------------------------------------------------------------- the trial

    def trial(self, T_world_tcp: npt.ArrayLike) -> TrialResult:
        """Run one grasp at TCP pose ``T_world_tcp`` (z = approach, x = closing) from rest."""
        T = np.asarray(T_world_tcp, dtype=np.float64)
        cfg, m, d = self.config, self.model, self.data
        mujoco.mj_setState(m, d, self._snapshot, _STATE)
        self._kinematic_filter(True)
        try:
            d.qpos[self._finger_qpos] = panda.MAX_WIDTH / 2.0
            if self._open_hand_collides_at(self._pregrasp(T) @ _T_TCP_HAND, cfg.pregrasp_depth):
                return TrialResult(Outcome.COLLISION, 0.0)
            free_share = self._free_share(T)
        finally:
            self._kinematic_filter(False)
        d.tree_asleep[:] = _AWAKE  # every trial's physics starts with all awake: none sees another
        m.opt.enableflags |= _SLEEP
        try:
            if free_share < 1.0:
                T = self._physical_approach(T, free_share)
            self._kinematic_filter(True)
            m.geom_margin[self._finger_geoms] = self._finger_margin
            try:
                width = self._preclose(T)
            finally:
                m.geom_margin[self._finger_geoms] = 0.0
                self._kinematic_filter(False)
            if width <= cfg.min_width:
                return TrialResult(Outcome.EMPTY, 0.0)
            return self._squeeze_and_lift(T, width)
        finally:
            m.opt.enableflags &= ~_SLEEP

    def _squeeze_and_lift(self, T: np.ndarray, width: float) -> TrialResult:
        """The squeeze and the lift, from the pre-closed hand at the grasp pose, with sleep on."""
        cfg, m, d = self.config, self.model, self.data
        self._place_hand(T, width)
        d.ctrl[self._gripper] = panda.GRASP_CTRL
        mujoco.mj_forward(m, d)

        dt = m.opt.timestep
        chunk = max(1, int(round(0.01 / dt)))
        for _ in range(max(1, int(round(cfg.close_time / (chunk * dt))))):
            mujoco.mj_step(m, d, nstep=chunk)
            if np.abs(d.qvel[self._finger_dof]).max() < cfg.settle_speed:
                break
        if panda.gripper_width(m, d) <= cfg.min_width:
            return TrialResult(Outcome.SQUEEZED, 0.0)
        held = self.held_object()
        if held < 0:
            return TrialResult(Outcome.SQUEEZED, panda.gripper_width(m, d))

        z0 = float(d.mocap_pos[self._mocap, 2])
        for k, rise in enumerate(self._lift_profile):
            d.mocap_pos[self._mocap, 2] = z0 + rise
            mujoco.mj_step(m, d)
            # Fingers closed on nothing stay closed under the squeeze, so the trial has failed.
            if k % chunk == 0 and (width := panda.gripper_width(m, d)) <= cfg.min_width:
                return TrialResult(Outcome.SLIPPED, width)
        mujoco.mj_step(m, d, nstep=max(0, int(round(self.physics.hold_time / dt))))
        mujoco.mj_forward(m, d)  # contacts of the final state
        width = panda.gripper_width(m, d)
        held = self.held_object()
        rose = held >= 0 and (d.xpos[self.object_bodies[held], 2] - self.rest_positions[held, 2]
                              > 0.5 * self.physics.lift_height)
        if width > cfg.min_width and rose:
            return TrialResult(Outcome.SUCCESS, width)
        return TrialResult(Outcome.SLIPPED, width)

    def held_object(self) -> int:
        """Index (in ``object_names``) of an object touching both fingers, or -1."""
        n = self.data.ncon
        if n == 0 or len(self.object_bodies) == 0:
            return -1
        geoms = self.data.contact.geom[:n]
        finger = self._finger_of[geoms]
        bodies = self.model.geom_bodyid[geoms]
        other = np.where(finger[:, 0] >= 0, bodies[:, 1], bodies[:, 0])
        side = finger.max(axis=1)
        both = set(other[side == 0].tolist()) & set(other[side == 1].tolist())
        for i, body in enumerate(self.object_bodies):
            if body in both:
                return i
        return -1
