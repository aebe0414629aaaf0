"""Seeded scene generators: VGN's ``packed`` and ``pile`` protocols on the table workspace.

Every generator is a pure function of its seed (MuJoCo is deterministic on one machine), so
the same seed gives the same ``scene.json``. A scene whose objects leave the workspace or do
not come to rest while settling is rejected and drawn again, for at most ``max_attempts``
attempts; then :class:`~nbv_mj.errors.NbvError` is raised. Object sets that cannot fit the
workspace at all are refused before any attempt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from nbv_mj.errors import InputError, NbvError
from nbv_mj.geometry import Box
from nbv_mj.robot import panda
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scenes.model import PlacedObject, Scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.workspace import WORKSPACE

@dataclass(frozen=True)
class SceneConfig:
    """Generation parameters; defaults follow VGN's protocols and the paper's setup."""

    min_objects: int = 4
    max_objects: int = 5
    scale_range: tuple[float, float] = (0.8, 1.0)
    placement_margin: float = 0.01  # packed footprints stay this far inside the workspace (m)
    clearance: float = 0.005  # packed: gap between footprints, so nothing touches at first (m)
    placement_tries: int = 20  # packed: positions drawn per object before it is left out
    arm_perturbation: float = 0.05  # rad, uniform per joint around the home configuration
    max_attempts: int = 20
    settle_time: float = 2.0  # s of simulated time per settling phase
    pile_box_height: float = 0.15  # m
    pile_drop_height: float = 0.2  # m, lowest object centre above the table
    pile_spread: float = 0.08  # m, drop centres keep this far from the box walls

    def __post_init__(self) -> None:
        if not 1 <= self.min_objects <= self.max_objects:
            raise InputError(f"SceneConfig needs 1 <= min_objects <= max_objects, got "
                             f"{self.min_objects} and {self.max_objects}")
        _check_scale_range("scale_range", self.scale_range)
        if self.max_attempts < 1 or self.placement_tries < 1:
            raise InputError("SceneConfig.max_attempts and placement_tries must be >= 1")

    def params(self) -> dict:
        """The fields as a JSON-like dict, for dataset manifests."""
        return asdict(self)


def _check_scale_range(name: str, value: tuple[float, float]) -> None:
    if len(value) != 2 or not 0 < value[0] <= value[1] or not np.isfinite(value[1]):
        raise InputError(f"SceneConfig.{name} must satisfy 0 < min <= max, got {value}")


def perturbed_home(rng: np.random.Generator, amplitude: float,
                   home: np.ndarray = panda.HOME) -> tuple[float, ...]:
    """The fixed home configuration with a small uniform perturbation, as in the paper."""
    q = np.asarray(home, dtype=np.float64) + rng.uniform(-amplitude, amplitude, size=7)
    return tuple(np.clip(q, panda.Q_MIN + 0.05, panda.Q_MAX - 0.05).tolist())


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))


def _random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple((q if q[0] >= 0 else -q).tolist())


def _fitting_models(models: Sequence[ObjectModel], config: SceneConfig, workspace: Box,
                    kind: str) -> list[ObjectModel]:
    """The models that fit the workspace footprint at their smallest scale; refuse if none does."""
    if not models:
        raise InputError("the object set is empty; pass a set with at least one object")
    room = np.subtract(workspace.upper[:2], workspace.lower[:2]) - 2 * config.placement_margin
    room = np.sort(room)
    smallest_scale = config.scale_range[0]
    footprints = {}
    for m in models:
        lo, hi = m.bounds(smallest_scale)
        footprints[m.name] = np.subtract(hi, lo)[:2]
    fitting = [m for m in models if np.all(np.sort(footprints[m.name]) <= room)]
    if not fitting:
        smallest = min(models, key=lambda m: float(np.prod(footprints[m.name])))
        raise NbvError(f"no object fits a {kind} scene: the smallest footprint, {smallest.name!r} "
                       f"at scale {smallest_scale}, is "
                       f"{np.round(footprints[smallest.name], 3).tolist()} m but "
                       f"the workspace leaves {np.round(room, 3).tolist()} m; use smaller objects "
                       "or a larger workspace")
    return fitting


def generate_packed(models: Sequence[ObjectModel], seed: int, object_set: str = "train",
                    config: SceneConfig = SceneConfig(), workspace: Box = WORKSPACE) -> Scene:
    """VGN's packed protocol: upright objects with random yaw and scale, footprints apart
    (no initial contact), dropped 2 mm onto the table and settled.

    Raises:
        NbvError: no valid scene in ``config.max_attempts`` attempts, or no object fits.
    """
    candidates = _fitting_models(models, config, workspace, "packed")
    by_name = {m.name: m for m in models}
    rng = np.random.default_rng(seed)
    for _ in range(config.max_attempts):
        placed = place_packed(candidates, rng, config, workspace)
        arm = perturbed_home(rng, config.arm_perturbation)
        if len(placed) < config.min_objects:
            continue
        scene = Scene("packed", seed, object_set, placed, arm)
        settled = _settle_and_check(scene, by_name, config, workspace)
        if settled is not None:
            return settled
    raise NbvError(f"could not generate a packed scene for seed {seed} in {config.max_attempts} "
                   f"attempts (needs {config.min_objects}+ objects that stay in the workspace); "
                   "use smaller objects, fewer objects or more attempts")


def place_packed(models: Sequence[ObjectModel], rng: np.random.Generator,
                 config: SceneConfig = SceneConfig(),
                 workspace: Box = WORKSPACE) -> tuple[PlacedObject, ...]:
    """One draw of VGN's packed placement, before any physics: ``min_objects`` to
    ``max_objects`` upright objects whose footprints lie in the workspace and keep
    ``config.clearance`` from each other; objects that find no free spot are left out."""
    count = int(rng.integers(config.min_objects, config.max_objects + 1))
    placed: list[PlacedObject] = []
    footprints: list[np.ndarray] = []
    for _ in range(count):
        model = models[int(rng.integers(len(models)))]
        found = _place_upright(model, f"object_{len(placed)}", rng, footprints, config, workspace)
        if found is not None:
            placed.append(found[0])
            footprints.append(found[1])
    return tuple(placed)


def _place_upright(model: ObjectModel, name: str, rng: np.random.Generator,
                   footprints: list[np.ndarray], config: SceneConfig,
                   workspace: Box) -> tuple[PlacedObject, np.ndarray] | None:
    """A random upright placement whose footprint (the rotated xy bounds, a rectangle) lies in
    the workspace and clears every earlier footprint; None after ``placement_tries`` draws."""
    scale = float(rng.uniform(*config.scale_range))
    lo, hi = model.bounds(scale)
    local = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    for _ in range(config.placement_tries):
        yaw = float(rng.uniform(0, 2 * np.pi))
        c, s = np.cos(yaw), np.sin(yaw)
        rotated = local @ np.array([[c, s], [-s, c]])
        # Draw the origin so that the rotated rectangle lies inside the margin-shrunk workspace.
        low = np.asarray(workspace.lower[:2]) + config.placement_margin - rotated.min(axis=0)
        high = np.asarray(workspace.upper[:2]) - config.placement_margin - rotated.max(axis=0)
        if np.any(high < low):
            continue
        xy = rng.uniform(low, high)
        corners = rotated + xy
        if all(_rectangles_apart(corners, other, config.clearance) for other in footprints):
            pos = (float(xy[0]), float(xy[1]), float(-lo[2] + 0.002))
            return PlacedObject(name, model.name, pos, _yaw_quat(yaw), scale), corners
    return None


def _rectangles_apart(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """True if two convex polygons ((4, 2) corners, in order) are at least ``gap`` apart along
    some edge normal (separating axis test)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            n = np.array([nx, ny]) / np.hypot(nx, ny)
            pa, pb = a @ n, b @ n
            if pa.min() - pb.max() >= gap or pb.min() - pa.max() >= gap:
                return True
    return False


def generate_pile(models: Sequence[ObjectModel], seed: int, object_set: str = "train",
                  config: SceneConfig = SceneConfig(), workspace: Box = WORKSPACE) -> Scene:
    """VGN's pile protocol: objects with random orientations dropped into a box on the
    workspace, settled, then the box is removed and the pile settles again.

    Raises:
        NbvError: no valid scene in ``config.max_attempts`` attempts, or no object fits.
    """
    candidates = _fitting_models(models, config, workspace, "pile")
    by_name = {m.name: m for m in models}
    rng = np.random.default_rng(seed)
    lo_xy = np.asarray(workspace.lower[:2]) + config.pile_spread
    hi_xy = np.maximum(np.asarray(workspace.upper[:2]) - config.pile_spread, lo_xy)
    for _ in range(config.max_attempts):
        count = int(rng.integers(config.min_objects, config.max_objects + 1))
        objs, top = [], 0.0
        for i in range(count):
            model = candidates[int(rng.integers(len(candidates)))]
            scale = float(rng.uniform(*config.scale_range))
            xy = rng.uniform(lo_xy, hi_xy)
            # Stack the drop heights by bounding spheres so no two objects start in contact.
            radius = float(np.linalg.norm(np.max(np.abs(model.bounds(scale)), axis=0)))
            z = max(config.pile_drop_height, radius + 0.005) if i == 0 else top + radius + 0.005
            top = z + radius
            objs.append(PlacedObject(f"object_{i}", model.name, (float(xy[0]), float(xy[1]), z),
                                     _random_quat(rng), scale))
        arm = perturbed_home(rng, config.arm_perturbation)
        box = _pile_box_hook(workspace, config.pile_box_height)
        boxed = Simulation(Scene("pile", seed, object_set, tuple(objs), arm), by_name,
                           extra_hooks=(box,))
        boxed.settle(config.settle_time)
        settled = _settle_and_check(boxed.settled_scene(), by_name, config, workspace)
        if settled is not None:
            return settled
    raise NbvError(f"could not generate a pile scene for seed {seed} in {config.max_attempts} "
                   "attempts (objects left the workspace or kept moving); use smaller or fewer "
                   "objects")


def _pile_box_hook(workspace: Box, height: float):
    def add(spec: mujoco.MjSpec) -> None:
        lo, hi = np.asarray(workspace.lower), np.asarray(workspace.upper)
        c, half, t = (lo + hi) / 2, (hi - lo) / 2, 0.005
        body = spec.worldbody.add_body(name="pile_box")
        walls = [(half[0] + t, 0, t, half[1]), (-half[0] - t, 0, t, half[1]),
                 (0, half[1] + t, half[0], t), (0, -half[1] - t, half[0], t)]
        for k, (dx, dy, sx, sy) in enumerate(walls):
            body.add_geom(name=f"pile_wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[sx, sy, height / 2], pos=[c[0] + dx, c[1] + dy, height / 2],
                          rgba=[0.5, 0.5, 0.5, 0.3])
    return add


def settle_scene(scene: Scene, models: dict[str, ObjectModel], config: SceneConfig = SceneConfig(),
                 workspace: Box = WORKSPACE, source: str = "scene") -> Scene:
    """Settle an explicit scene (e.g. from YAML) and return it with the settled poses.

    Raises:
        InputError: an object starts more than 5 mm inside the table or another object, leaves
            the workspace while settling, or is still moving after ``config.settle_time``; the
            message names ``source`` and the objects.
    """
    sim = Simulation(scene, models)
    overlapping = sim.penetrating_objects(0.005)
    if overlapping:
        raise InputError(f"{source}: objects {overlapping} start inside the table or another "
                         "object (by more than 5 mm); raise them or move them apart")
    at_rest = sim.settle(config.settle_time)
    outside = sim.objects_outside(workspace)
    if outside:
        raise InputError(f"{source}: objects {outside} left the workspace "
                         f"{list(workspace.lower)}..{list(workspace.upper)} while settling; move "
                         "them inward or give them stable poses")
    if not at_rest:
        linear, angular = sim.max_object_speeds()
        raise InputError(f"{source}: objects still move after {config.settle_time} s of settling "
                         f"({linear:.3f} m/s, {angular:.2f} rad/s); give them stable poses")
    return sim.settled_scene()


def _settle_and_check(scene: Scene, models: dict[str, ObjectModel], config: SceneConfig,
                      workspace: Box) -> Scene | None:
    """Settle the physics; None if an object kept moving or ended outside the workspace."""
    sim = Simulation(scene, models)
    if not sim.settle(config.settle_time):
        return None
    return sim.settled_scene() if not sim.objects_outside(workspace) else None


@dataclass(frozen=True)
class ReferenceSceneConfig:
    """The authors' code's random scene (docs/protocol.md), in our world: the workspace floor
    is the table at z = 0 instead of their support plane at 0.2 m."""

    objects: int = 4  # drawn with replacement from the set
    scale_range: tuple[float, float] = (0.8, 1.0)
    centre_range: tuple[float, float] = (0.2, 0.8)  # of the workspace side: its central 18 cm
    drop_height: float = 0.002  # m, the object's bottom above the table
    placement_tries: int = 10  # per object; then the object is left out
    arm_home: tuple[float, ...] = (0.0, -1.39, 0.0, -2.36, 0.0, 1.57, 0.79)
    arm_perturbation: float = 0.08  # rad, uniform per joint

    def __post_init__(self) -> None:
        _check_scale_range("scale_range", self.scale_range)
        if self.objects < 1 or self.placement_tries < 1:
            raise InputError("ReferenceSceneConfig.objects and placement_tries must be >= 1")


_PARKED = 10.0  # m: objects not placed yet wait this far away, out of every contact


def generate_reference(models: Sequence[ObjectModel], seed: int, object_set: str = "test",
                       config: ReferenceSceneConfig = ReferenceSceneConfig(),
                       workspace: Box = WORKSPACE) -> Scene:
    """The authors' random scene: ``config.objects`` upright objects with random model, scale and
    yaw, centred in the central part of the workspace, each at most ``placement_tries`` times
    until it touches nothing (the arm included); no settling. The models and scales are drawn
    first, then the placements (one compiled model for all tries).

    Raises:
        InputError: the object set is empty.
    """
    if not models:
        raise InputError("the object set is empty; pass a set with at least one object")
    rng = np.random.default_rng(seed)
    picks = [models[int(rng.integers(len(models)))] for _ in range(config.objects)]
    scales = [float(rng.uniform(*config.scale_range)) for _ in picks]
    arm = perturbed_home(rng, config.arm_perturbation, np.asarray(config.arm_home))
    parked = tuple(PlacedObject(f"object_{i}", m.name, (_PARKED + i, _PARKED, _PARKED), (1.0, 0.0, 0.0, 0.0), s)
                   for i, (m, s) in enumerate(zip(picks, scales)))
    sim = Simulation(Scene("packed", seed, object_set, parked, arm), {m.name: m for m in picks})
    lo_xy = np.asarray(workspace.lower[:2]) + config.centre_range[0] * workspace.size
    hi_xy = np.asarray(workspace.lower[:2]) + config.centre_range[1] * workspace.size
    placed = []
    for obj, model in zip(parked, picks):
        geoms = sim.object_geoms(obj.name)
        others = np.setdiff1d(np.flatnonzero((sim.model.geom_contype | sim.model.geom_conaffinity) > 0), geoms)
        adr = sim.model.jnt_qposadr[sim.model.body_jntadr[sim.object_body_ids[obj.name]]]
        z = float(config.drop_height - model.bounds(obj.scale)[0][2])
        for _ in range(config.placement_tries):
            xy = rng.uniform(lo_xy, hi_xy)
            quat = _yaw_quat(float(rng.uniform(0.0, 2.0 * np.pi)))
            sim.data.qpos[adr:adr + 7] = [xy[0], xy[1], z, *quat]
            mujoco.mj_forward(sim.model, sim.data)
            if sim.contacts_between(geoms, others) == 0:
                placed.append(PlacedObject(obj.name, obj.model, (float(xy[0]), float(xy[1]), z), quat, obj.scale))
                break
        else:
            sim.data.qpos[adr:adr + 3] = obj.position  # left out: back out of the way
    return Scene("packed", seed, object_set, tuple(placed), arm)
