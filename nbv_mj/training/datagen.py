"""Self-supervised grasp-data generation in MuJoCo, as VGN generates its training set.

Per scene (one task for a worker process):

1. **Scene**: a seeded packed or pile scene from the project's generators (built and settled
   in the arm's world), rebuilt with the same settled object poses in the free-hand world
   (:class:`~nbv_mj.training.grasp_trial.GraspWorld`), compiled once.
2. **TSDF**: 1 to 6 depth views (random count) from the rig's free camera, fused over the
   workspace cube (:mod:`nbv_mj.training.rig`). Half of the scenes see views scattered on a
   spherical cap around the workspace centre; the other half see the views the policies take
   (:func:`~nbv_mj.training.rig.sample_views`): a wrist-camera path that starts at a top or
   15-30 degree side-top view of one object and moves along a short arc around it.
3. **Candidates**: TSDF surface points above the table, approach = inward normal, a uniform
   random rotation about the approach axis and a uniform random depth of the TCP into the
   surface; candidates approaching from below (normal pointing down) are never drawn.
4. **Labels**: each candidate is one trial from the scene's rest state
   (:meth:`GraspWorld.trial`): collision-free approach, close with force, lift. A success is
   re-tried at ``robust.repeats`` perturbed poses and stays a positive only if a share
   ``robust.hold_share`` of them hold (:func:`~nbv_mj.training.robust_labels.robust_trial`).

Scenes go to incremental shards through :class:`~nbv_mj.training.dataset.ShardWriter` (task
frame positions in metres, ``R_task_tcp`` as an xyzw quaternion, final width, label). Scene
``i`` of a run depends only on the run seed, ``i`` and the parameters, so a resumed run skips
the scenes already stored and a changed parameter set is refused by the writer.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import threading
import time
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from nbv_mj.configs import check_literals
from nbv_mj.errors import ConfigError, InputError, NbvError
from nbv_mj.executor import Job, TaskFailure, WorkerContext, run_tasks
from nbv_mj.geometry import Intrinsics, make_pose
from nbv_mj.physics import PhysicsConfig
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scenes.generate import SceneConfig, generate_packed, generate_pile
from nbv_mj.sim.scenes.make import SCENE_KINDS
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.training.grasp_trial import GraspWorld, Outcome, TrialConfig
from nbv_mj.training.robust_labels import Perturbation, robust_trial
from nbv_mj.training.rig import (
    CAMERA,
    TRUNCATION_VOXELS,
    camera_hook,
    fuse_views,
    sample_views,
)
from nbv_mj.workspace import GRID_SIZE, WORKSPACE

# Bump when a change to this module or the trial changes what a seed produces, so that a
# resumed run never mixes data of two versions.
DATAGEN_VERSION = 5  # 2: half the scenes see policy-like view paths; 3: robust labels;
# 4: the trial approaches as the arm does, and blocked candidates get a trial too; 5: the real
# Franka hand's collision boxes
SCENE_ATTEMPTS = 3  # generator seeds tried per scene before giving up
MAX_DRAWS = 10  # candidates drawn per stored grasp at most (see label_candidates)
RETRY_KEY = 1_000  # the robust re-trials' seed key, apart from the scene attempts' (scene_seeds)


@dataclass(frozen=True)
class DatagenConfig:
    """One data-generation run.

    Attributes:
        scene: ``"packed"`` or ``"pile"``.
        objects: Object set name (``train``, ``vgn-packed``, ``vgn-pile``, ...) or a folder.
        grasps: Labelled grasps wanted in ``out`` in total; the run covers scenes
            ``0 .. ceil(grasps / grasps_per_scene) - 1`` and skips those already stored, so a
            larger value extends an earlier run.
        out: Dataset directory (created; resumed when it exists).
        workers: Worker processes; 0 = one per CPU core.
        seed: Run seed; scene ``i`` uses seeds derived from ``(seed, i)``.
        grasps_per_scene: Trials per scene (VGN samples 120 per scene).
        yaws: Rotations about the approach axis examined per candidate, as VGN tries several:
            the open hand is checked kinematically at ``yaws`` evenly spaced angles (from the
            candidate's random one) and the trial runs at the middle of the longest run of
            contact-free ones. 1 = the random angle alone.
        views: Inclusive range of the number of fused depth views per scene.
        view_distance: Range of the camera distance from the workspace centre, m (scattered
            views).
        view_polar: Range of the camera direction's angle from the vertical, degrees
            (scattered views).
        path_share: Share of scenes whose views follow a policy-like camera path instead.
        path_distance: Range of the path's distance from the object it looks at, m (the
            policies' views: 0.5 x box height + 0.3 m).
        path_polar: Range of the side-top path's angle from the vertical, degrees (Table I).
        path_top_share: Share of paths that start from a top view (straight down).
        path_step: Range of the azimuth step between consecutive views of a path, degrees.
        depth_range: Range of the TCP's depth into the surface along the approach, m
            (negative: in front of the surface). The pads reach 1 cm past the TCP and the
            palm starts 4.5 cm behind it.
        keep_blocked: Share of the candidates blocked at every yaw that is kept (and tried).
        min_point_height: Surface points lower than this above the table are skipped, m.
        max_approach_up: Largest upward component of an approach direction (a unit vector):
            candidates approaching from further below are skipped.
        intrinsics: Depth camera intrinsics.
        trial: Grasp trial parameters.
        robust: The perturbed re-trials of a success, and the share of them that must hold
            for a positive; None: one trial per candidate.
        physics: The free-hand world's physics, grasp force and lift (the manifest records
            it and its hash; the experiments' arm world runs the default).
        scene_config: Scene generator parameters.
        tsdf_backend: ``"warp"`` (the kernels) or ``"numpy"`` (for machines without Warp;
            :func:`~nbv_mj.training.rig.new_tsdf`); both give the same grid, so it is not a
            data parameter.
        scenes_per_shard: Scenes per shard file (storage only; not a data parameter).
        progress: Show a progress bar.
        ray: Run the scenes on this Ray cluster (``HOST:PORT`` or ``auto``, docs/cluster.md)
            instead of local workers (not a data parameter).
    """

    scene: str = "packed"
    objects: str = "train"
    grasps: int = 10_000
    out: str = "runs/datagen"
    workers: int = 0
    seed: int = 0
    grasps_per_scene: int = 120
    yaws: int = 12
    views: tuple[int, int] = (1, 6)
    view_distance: tuple[float, float] = (0.4, 0.7)
    view_polar: tuple[float, float] = (0.0, 60.0)
    path_share: float = 0.5
    path_distance: tuple[float, float] = (0.3, 0.45)
    path_polar: tuple[float, float] = (15.0, 30.0)
    path_top_share: float = 0.2
    path_step: tuple[float, float] = (5.0, 30.0)
    depth_range: tuple[float, float] = (-0.005, 0.04)
    keep_blocked: float = 0.2
    min_point_height: float = 0.005
    max_approach_up: float = 0.1
    intrinsics: Intrinsics = field(default_factory=Intrinsics)
    trial: TrialConfig = field(default_factory=TrialConfig)
    robust: Perturbation | None = field(default_factory=Perturbation)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    scene_config: SceneConfig = field(default_factory=SceneConfig)
    tsdf_backend: Literal["warp", "numpy"] = "warp"
    scenes_per_shard: int = 32
    progress: bool = True
    ray: str | None = None

    def __post_init__(self) -> None:
        check_literals(self)
        if self.scene not in SCENE_KINDS:
            raise ConfigError(f"scene must be one of {SCENE_KINDS}, got {self.scene!r}")
        for name in ("grasps", "grasps_per_scene", "yaws", "scenes_per_shard"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ConfigError(f"{name} must be a positive integer, got {getattr(self, name)!r}")
        if int(self.workers) != self.workers or self.workers < 0:
            raise ConfigError(f"workers must be >= 0 (0 = all cores), got {self.workers!r}")
        lo, hi = self.views
        if not (int(lo) == lo and int(hi) == hi and 1 <= lo <= hi):
            raise ConfigError(f"views must be an integer range 1 <= min <= max, got {self.views}")
        _check_range("view_distance", self.view_distance, 0.05, 1.5)
        _check_range("view_polar", self.view_polar, 0.0, 89.0)
        _check_range("depth_range", self.depth_range, -0.04, 0.045)
        if not 0.0 < self.keep_blocked <= 1.0:
            raise ConfigError(f"keep_blocked must be in (0, 1], got {self.keep_blocked}")
        _check_range("path_distance", self.path_distance, 0.05, 1.5)
        _check_range("path_polar", self.path_polar, 0.0, 89.0)
        _check_range("path_step", self.path_step, 0.0, 180.0)
        for name in ("path_share", "path_top_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")

    @property
    def n_scenes(self) -> int:
        return math.ceil(self.grasps / self.grasps_per_scene)

    def params(self, models: Sequence[ObjectModel]) -> dict:
        """The parameters that decide the data, as stored in the dataset manifest."""
        names = "\n".join(sorted(m.name for m in models))
        return {
            "datagen_version": DATAGEN_VERSION,
            "scene": self.scene,
            "objects": str(self.objects),
            "object_count": len(models),
            "object_names_sha1": hashlib.sha1(names.encode()).hexdigest(),
            "seed": int(self.seed),
            "grasps_per_scene": int(self.grasps_per_scene),
            "yaws": int(self.yaws),
            "views": list(self.views),
            "view_distance": list(self.view_distance),
            "view_polar": list(self.view_polar),
            "path_share": self.path_share,
            "path_distance": list(self.path_distance),
            "path_polar": list(self.path_polar),
            "path_top_share": self.path_top_share,
            "path_step": list(self.path_step),
            "depth_range": list(self.depth_range),
            "keep_blocked": self.keep_blocked,
            "min_point_height": self.min_point_height,
            "max_approach_up": self.max_approach_up,
            "intrinsics": asdict(self.intrinsics),
            "trial": asdict(self.trial),
            "robust": None if self.robust is None else asdict(self.robust),
            "physics": self.physics.params(),
            "physics_sha256": self.physics.sha256(),
            "scene_config": self.scene_config.params(),
            "workspace_lower": list(WORKSPACE.lower),
            "size": WORKSPACE.size,
            "resolution": GRID_SIZE,
            "voxel_size": WORKSPACE.size / GRID_SIZE,
            "truncation_voxels": TRUNCATION_VOXELS,
            "mujoco": mujoco.__version__,
        }


def _check_range(name: str, value: Sequence[float], lo: float, hi: float) -> None:
    a, b = value
    if not (np.isfinite(a) and np.isfinite(b) and lo <= a <= b <= hi):
        raise ConfigError(f"{name} must be a range {lo} <= min <= max <= {hi}, got {tuple(value)}")


@dataclass
class SceneResult:
    """One scene's TSDF, its labelled grasps (task frame) and what it cost."""

    scene_id: int
    values: np.ndarray
    weights: np.ndarray
    positions: np.ndarray  # (G, 3) m
    quaternions: np.ndarray  # (G, 4) xyzw
    widths: np.ndarray  # (G,) m
    labels: np.ndarray  # (G,) uint8
    outcomes: np.ndarray  # (G,) Outcome values
    timing: dict[str, float]  # CPU seconds of this process per phase
    trials: int = 0  # physics trials run, robust re-trials included


# --------------------------------------------------------------------------------- one scene


def scene_seeds(run_seed: int, scene_id: int, attempt: int) -> tuple[int, np.random.Generator]:
    """Generator seed and sampling RNG of one scene attempt, derived from the run seed."""
    seq = np.random.SeedSequence(entropy=int(run_seed), spawn_key=(int(scene_id), int(attempt)))
    gen_seq, sample_seq = seq.spawn(2)
    return int(gen_seq.generate_state(1)[0]), np.random.default_rng(sample_seq)


def sample_candidates(points: np.ndarray, normals: np.ndarray, count: int, rng: np.random.Generator,
                      config: DatagenConfig) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``count`` grasp candidates at TSDF surface points (task frame).

    Returns:
        ``(positions (G, 3), rotations (G, 3, 3))``: TCP position and ``R_task_tcp`` with
        z = approach = -normal; G < ``count`` only when no point qualifies (then G = 0).
    """
    keep = (points[:, 2] >= config.min_point_height) & (-normals[:, 2] <= config.max_approach_up)
    points, normals = points[keep], normals[keep]
    if len(points) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3, 3))
    size = WORKSPACE.size
    positions, rotations = [], []
    have = 0
    for _ in range(10):  # candidates leave the grid only near its faces: a few rounds suffice
        if have >= count:
            break
        n = 2 * (count - have)
        idx = rng.integers(len(points), size=n)
        z = -normals[idx]
        # A reference axis not parallel to z, then a uniform rotation about z.
        ref = np.where(np.abs(z[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
        x0 = np.cross(ref, z)
        x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
        y0 = np.cross(z, x0)
        yaw = rng.uniform(0.0, 2.0 * np.pi, size=(n, 1))
        x = np.cos(yaw) * x0 + np.sin(yaw) * y0
        y = np.cross(z, x)
        depth = rng.uniform(*config.depth_range, size=(n, 1))
        pos = points[idx] + depth * z
        inside = np.all((pos >= 0.0) & (pos < size), axis=1)
        positions.append(pos[inside])
        rotations.append(np.stack([x, y, z], axis=-1)[inside])
        have += int(inside.sum())
    return np.concatenate(positions)[:count], np.concatenate(rotations)[:count]


def best_yaw(free: np.ndarray) -> float:
    """Angle (rad) at the middle of the longest circular run of True among evenly spaced yaws.

    ``free[k]`` belongs to the angle ``2 pi k / K``. All True gives 0 (any angle fits); all
    False gives 0 too, so the trial reports the collision.
    """
    K = len(free)
    if free.all() or not free.any():
        return 0.0
    start = int(np.flatnonzero(~free)[0]) + 1  # begin right after a blocked yaw: runs don't wrap
    rolled = np.roll(free, -start)
    best_len, best_mid, run = 0, 0.0, 0
    for i, ok in enumerate(np.append(rolled, False)):
        if ok:
            run += 1
        elif run:
            if run > best_len:
                best_len, best_mid = run, i - 1 - (run - 1) / 2.0
            run = 0
    return 2.0 * np.pi * ((best_mid + start) % K) / K


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def label_candidates(world: GraspWorld, points: np.ndarray, normals: np.ndarray,
                     rng: np.random.Generator, config: DatagenConfig,
                     retry_rng: np.random.Generator | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Draw candidates at the surface points and label ``grasps_per_scene`` of them by trials
    (robust ones with ``config.robust``, perturbed by ``retry_rng``).

    A candidate whose open hand touches something at every examined yaw (``blocked``) is kept
    only with probability ``keep_blocked`` (always after ``MAX_DRAWS`` candidates per stored
    grasp), so that such mostly hopeless grasps do not crowd out the rest. A kept one gets its
    trial at the candidate's own yaw: the arm pushes past what it brushes, so it is not a
    collision unless its pre-grasp is (the trial's rule).

    Returns:
        ``(positions (G, 3), R_task_tcp (G, 3, 3), outcomes (G,), widths (G,), trials)``, task
        frame; ``trials`` counts the physics trials run.
    """
    T_world_task = make_pose(np.eye(3), WORKSPACE.lower)
    yaws = 2.0 * np.pi * np.arange(config.yaws) / config.yaws
    count = config.grasps_per_scene
    positions, rotations, outcomes, widths = [], [], [], []
    pool_p, pool_R, i, draws, trials = np.zeros((0, 3)), np.zeros((0, 3, 3)), 0, 0, 0
    while len(outcomes) < count:
        if i == len(pool_p):
            pool_p, pool_R, i = (*sample_candidates(points, normals, count, rng, config), 0)
            if len(pool_p) == 0:
                break
        p, R = pool_p[i], pool_R[i]
        i += 1
        draws += 1
        free = world.free_yaws(T_world_task @ make_pose(R, p), yaws)
        if not free.any() and draws <= MAX_DRAWS * count and rng.random() >= config.keep_blocked:
            continue
        R = R @ _rot_z(best_yaw(free))
        T = T_world_task @ make_pose(R, p)
        if config.robust is None:
            result, ran = world.trial(T), 1
        else:
            result, ran = robust_trial(world, T, config.robust, retry_rng)
        outcome, width = result.outcome, result.width
        trials += ran
        positions.append(p)
        rotations.append(R)
        outcomes.append(outcome)
        widths.append(width)
    n = len(outcomes)
    return (np.reshape(positions, (n, 3)), np.reshape(rotations, (n, 3, 3)),
            np.array(outcomes, dtype=np.uint8), np.array(widths, dtype=np.float32), trials)


def draw_scene(scene_id: int, config: DatagenConfig,
               models: Sequence[ObjectModel]) -> tuple[Scene, np.random.Generator]:
    """Scene ``scene_id`` of ``config``'s dataset and the RNG its views and candidates use."""
    generate = generate_packed if config.scene == "packed" else generate_pile
    error: Exception | None = None
    for attempt in range(SCENE_ATTEMPTS):
        gen_seed, rng = scene_seeds(config.seed, scene_id, attempt)
        try:
            return generate(models, gen_seed, str(config.objects), config.scene_config), rng
        except NbvError as exc:  # the generator gave up on this seed: draw another
            error = exc
    raise NbvError(f"scene {scene_id}: no valid {config.scene} scene in {SCENE_ATTEMPTS} "
                   f"seeds ({error})")


def generate_scene(scene_id: int, config: DatagenConfig, models: Sequence[ObjectModel],
                   keep_world: bool = False) -> SceneResult | tuple[SceneResult, GraspWorld]:
    """Everything for one scene: generate, fuse views, sample and run the grasp trials; with
    ``keep_world`` also the scene's :class:`GraspWorld`, to try more grasps in it."""
    t0 = time.process_time()
    scene, rng = draw_scene(scene_id, config, models)
    t1 = time.process_time()
    by_name = {m.name: m for m in models}
    world = GraspWorld(scene, by_name, config.trial, config.intrinsics,
                       extra_hooks=(camera_hook(config.intrinsics),), physics=config.physics)
    t2 = time.process_time()
    with DepthCamera(world.model, CAMERA, config.intrinsics) as camera:
        views = sample_views(rng, config, world.rest_positions)
        tsdf = fuse_views(world, camera, views, config.intrinsics, config.tsdf_backend)
    values, weights = tsdf.values.copy(), tsdf.weights.copy()
    t3 = time.process_time()
    points, normals = tsdf.surface_points()
    retry_rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(scene_id, RETRY_KEY)))
    positions, rotations, outcomes, widths, trials = label_candidates(world, points, normals, rng, config,
                                                                      retry_rng)
    t4 = time.process_time()
    labels = (outcomes == Outcome.SUCCESS).astype(np.uint8)
    quats = Rotation.from_matrix(rotations).as_quat() if len(rotations) else np.zeros((0, 4))
    timing = {"scene_s": t1 - t0, "world_s": t2 - t1, "views_s": t3 - t2, "trials_s": t4 - t3}
    widths = np.where(labels == 1, widths, 0.0).astype(np.float32)
    result = SceneResult(scene_id, values, weights, positions.astype(np.float32),
                         quats.astype(np.float32), widths, labels, outcomes, timing, trials)
    return (result, world) if keep_world else result


# --------------------------------------------------------------------------------- the run

def datagen_job(config: DatagenConfig, models: list[ObjectModel]) -> Job:
    """The executor's job of the scenes; it ships the meshes to Ray's workers."""
    return Job(start_datagen_worker, (config, models), datagen_scene, tuple(p for m in models for p in m.mesh_files))


def start_datagen_worker(context: WorkerContext, config: DatagenConfig,
                         models: list[ObjectModel]) -> tuple[DatagenConfig, list[ObjectModel]]:
    """A worker's setup: its copies of the meshes, and the TSDF kernel where the run uses Warp."""
    if config.tsdf_backend == "warp":
        from nbv_mj.kernels.warm import warm_up  # imported here: the numpy backend runs without Warp

        warm_up(("tsdf",))
    return config, [m.with_meshes_at(context.local) for m in models]


def datagen_scene(worker: tuple[DatagenConfig, list[ObjectModel]], scene_id: int) -> SceneResult:
    """Scene ``scene_id`` in a worker set up by :func:`start_datagen_worker`."""
    config, models = worker
    return generate_scene(scene_id, config, models)


def run_datagen(config: DatagenConfig) -> dict:
    """Generate (or resume) a grasp dataset in ``config.out``; returns a summary.

    Ctrl-C or SIGTERM stops it with the finished scenes written (``interrupted`` in the summary).

    Raises:
        InputError: an empty or unknown object set, or ``out`` holding a dataset made with
            different parameters.
    """
    from tqdm import tqdm

    # Imported here: the dataset module pulls in torch, which the workers never need.
    from nbv_mj.training.dataset import ShardWriter

    models = load_object_set(config.objects)
    if not models:
        raise InputError(f"object set {config.objects!r} is empty; pass a set or folder with "
                         "objects")
    start = time.perf_counter()
    with ShardWriter(config.out, config.params(models), config.scenes_per_shard) as writer:
        done_before = len(writer.done_scene_ids)
        todo = [i for i in range(config.n_scenes) if i not in writer.done_scene_ids]
        workers = min(config.workers or os.cpu_count() or 1, max(1, len(todo)))
        counts: Counter = Counter()
        timing: Counter = Counter()
        scenes = grasps = positives = physics_trials = 0
        bar = tqdm(total=len(todo) * config.grasps_per_scene, unit="grasp",
                   disable=not config.progress, desc=f"datagen {config.scene}", smoothing=0.05)
        interrupted = False
        with bar, _sigterm_as_interrupt():
            try:
                for result in _results(todo, config, models, workers):
                    writer.add_scene(result.scene_id, result.values, result.weights,
                                     result.positions, result.quaternions, result.widths,
                                     result.labels)
                    counts.update(Outcome(o).name.lower() for o in result.outcomes)
                    timing.update(result.timing)
                    physics_trials += result.trials
                    scenes += 1
                    grasps += len(result.labels)
                    positives += int(result.labels.sum())
                    bar.set_postfix(pos=f"{positives / max(grasps, 1):.0%}", refresh=False)
                    bar.update(len(result.labels))
            except KeyboardInterrupt:  # the finished scenes are kept: resume with the same config
                interrupted = True
    wall = time.perf_counter() - start
    return {
        "out": str(Path(config.out)),
        "scene": config.scene,
        "objects": str(config.objects),
        "scenes_done_before": done_before,
        "scenes": scenes,
        "interrupted": interrupted,
        "grasps": grasps,
        "positives": positives,
        "positive_rate": positives / grasps if grasps else 0.0,
        "outcomes": dict(counts),
        "physics_trials": physics_trials,
        "workers": workers,
        "wall_s": wall,
        "grasps_per_s": grasps / wall if wall > 0 else 0.0,
        "cpu_s": dict(timing),
    }


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (``kill``, ``timeout``, a scheduler's stop) ends the run like Ctrl-C: the finished
    scenes are written, not lost with the writer's queue. A process started in the background
    by a non-interactive shell ignores SIGINT, so this is how such a run is stopped cleanly."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _results(todo: list[int], config: DatagenConfig, models: list[ObjectModel], workers: int):
    """Scene results in completion order: on a Ray cluster, in this process for one worker, else
    from a pool. A scene that raises is skipped with a warning and a line in
    ``OUT/failed_scenes.jsonl`` (a resume tries it again)."""
    processes = None if workers == 1 else workers
    with contextlib.closing(run_tasks(datagen_job(config, models), todo, processes, config.ray)) as results:
        for out in results:
            if not isinstance(out, TaskFailure):
                yield out
                continue
            warnings.warn(f"datagen scene {out.item} failed and is skipped: {out.reason}")
            with open(Path(config.out) / "failed_scenes.jsonl", "a") as f:
                f.write(json.dumps({"scene_id": out.item, "seed": config.seed, "reason": out.reason}) + "\n")
