"""Seeded scene generators: VGN's ``packed`` and ``pile`` protocols on the table workspace.

Every generator is a pure function of its seed (MuJoCo is deterministic on one machine), so
the same seed gives the same ``scene.json``. A scene whose objects leave the workspace while
settling is rejected and drawn again, for at most ``max_attempts`` attempts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from nbv_mj.errors import NbvError
from nbv_mj.sim import panda
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scene import PlacedObject, Scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.workspace import WORKSPACE, Workspace


@dataclass(frozen=True)
class SceneConfig:
    """Generation parameters; defaults follow VGN's protocols and the paper's setup."""

    min_objects: int = 4
    max_objects: int = 5
    scale_range: tuple[float, float] = (0.8, 1.0)
    placement_margin: float = 0.02  # keep footprints this far inside the workspace
    arm_perturbation: float = 0.05  # rad, uniform per joint around the home configuration
    max_attempts: int = 20
    settle_time: float = 2.0
    pile_box_height: float = 0.15
    pile_drop_height: float = 0.2


def perturbed_home(rng: np.random.Generator, amplitude: float) -> tuple[float, ...]:
    """The fixed home configuration with a small uniform perturbation, as in the paper."""
    q = panda.HOME + rng.uniform(-amplitude, amplitude, size=7)
    return tuple(np.clip(q, panda.Q_MIN + 0.05, panda.Q_MAX - 0.05).tolist())


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))


def _random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple((q if q[0] >= 0 else -q).tolist())


def _check_models(models: Sequence[ObjectModel]) -> None:
    if not models:
        raise NbvError("the object set is empty; pass a set with at least one object")


def generate_packed(models: Sequence[ObjectModel], seed: int, object_set: str = "train",
                    config: SceneConfig = SceneConfig(), workspace: Workspace = WORKSPACE) -> Scene:
    """Upright objects with random yaw and scale, placed without initial contact, then settled."""
    _check_models(models)
    by_name = {m.name: m for m in models}
    rng = np.random.default_rng(seed)
    for _ in range(config.max_attempts):
        count = int(rng.integers(config.min_objects, config.max_objects + 1))
        placed: list[tuple[PlacedObject, np.ndarray, float]] = []
        for i in range(count):
            model = models[int(rng.integers(len(models)))]
            obj = _place_upright(model, f"object_{i}", rng, placed, config, workspace)
            if obj is not None:
                placed.append(obj)
        scene = Scene("packed", seed, object_set, tuple(p[0] for p in placed),
                      perturbed_home(rng, config.arm_perturbation))
        settled = _settle_and_check(scene, by_name, config, workspace)
        if settled is not None and len(settled.objects) >= 1:
            return settled
    raise NbvError(f"could not generate a packed scene for seed {seed} in {config.max_attempts} attempts")


def _place_upright(model: ObjectModel, name: str, rng: np.random.Generator,
                   placed: list[tuple[PlacedObject, np.ndarray, float]], config: SceneConfig,
                   workspace: Workspace, tries: int = 20) -> tuple[PlacedObject, np.ndarray, float] | None:
    """Sample a collision-free upright placement (footprints as circles), or None."""
    scale = float(rng.uniform(*config.scale_range))
    lo, hi = model.bounds(scale)
    radius = float(np.linalg.norm(np.maximum(np.abs(lo[:2]), np.abs(hi[:2]))))
    for _ in range(tries):
        yaw = float(rng.uniform(0, 2 * np.pi))
        inner_lo = np.asarray(workspace.lower[:2]) + radius + config.placement_margin
        inner_hi = np.asarray(workspace.upper[:2]) - radius - config.placement_margin
        if np.any(inner_hi <= inner_lo):
            return None
        xy = rng.uniform(inner_lo, inner_hi)
        if all(np.linalg.norm(xy - q_xy) > radius + r + 0.005 for _, q_xy, r in placed):
            pos = (float(xy[0]), float(xy[1]), float(-lo[2] + 0.002))
            return PlacedObject(name, model.name, pos, _yaw_quat(yaw), scale), xy, radius
    return None


def generate_pile(models: Sequence[ObjectModel], seed: int, object_set: str = "train",
                  config: SceneConfig = SceneConfig(), workspace: Workspace = WORKSPACE) -> Scene:
    """Objects dropped with random orientations into a box that is then removed."""
    _check_models(models)
    by_name = {m.name: m for m in models}
    rng = np.random.default_rng(seed)
    for _ in range(config.max_attempts):
        count = int(rng.integers(config.min_objects, config.max_objects + 1))
        objs = []
        for i in range(count):
            model = models[int(rng.integers(len(models)))]
            scale = float(rng.uniform(*config.scale_range))
            xy = rng.uniform(np.asarray(workspace.lower[:2]) + 0.08, np.asarray(workspace.upper[:2]) - 0.08)
            z = config.pile_drop_height + 0.12 * i
            objs.append(PlacedObject(f"object_{i}", model.name, (float(xy[0]), float(xy[1]), z),
                                     _random_quat(rng), scale))
        scene = Scene("pile", seed, object_set, tuple(objs), perturbed_home(rng, config.arm_perturbation))
        boxed = Simulation(scene, by_name, extra_hooks=(_pile_box_hook(workspace, config.pile_box_height),))
        boxed.settle(config.settle_time)
        settled = _settle_and_check(boxed.settled_scene(), by_name, config, workspace)
        if settled is not None:
            return settled
    raise NbvError(f"could not generate a pile scene for seed {seed} in {config.max_attempts} attempts")


def _pile_box_hook(workspace: Workspace, height: float):
    def add(spec: mujoco.MjSpec) -> None:
        lo, hi = np.asarray(workspace.lower), np.asarray(workspace.upper)
        c, half, t = (lo + hi) / 2, (hi - lo) / 2, 0.005
        body = spec.worldbody.add_body(name="pile_box")
        for k, (dx, dy, sx, sy) in enumerate([(half[0] + t, 0, t, half[1]), (-half[0] - t, 0, t, half[1]),
                                               (0, half[1] + t, half[0], t), (0, -half[1] - t, half[0], t)]):
            body.add_geom(name=f"pile_wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, height / 2],
                          pos=[c[0] + dx, c[1] + dy, height / 2], rgba=[0.5, 0.5, 0.5, 0.3])
    return add


def _settle_and_check(scene: Scene, models: dict[str, ObjectModel], config: SceneConfig,
                      workspace: Workspace) -> Scene | None:
    """Settle the physics; None if any object ended outside the workspace."""
    sim = Simulation(scene, models)
    sim.settle(config.settle_time)
    for name in scene.object_names():
        lo, hi = sim.object_bbox(name)
        centre = (lo + hi) / 2
        if not workspace.contains(centre) or lo[2] < -0.01:
            return None
    return sim.settled_scene()
