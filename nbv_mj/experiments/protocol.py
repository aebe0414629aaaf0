"""Which scenes are posed and how the policy runs: the authors' ``reference`` protocol or ours.

``reference`` follows the authors' code point by point (docs/protocol.md): their random scene,
arm pose and camera, their detection settings and stop tests, and above all their scene filter:
a drawn scene is kept only if the run's own detector, given a 4-view reconstruction of the
fixed workspace, finds a confident grasp on the target (:func:`scene_is_valid`); else it is
drawn again, at most ``MAX_DRAWS`` times per trial. ``unfiltered`` is the project's own
protocol: every drawn scene is posed, with our camera, arm pose and policy defaults.

Both give the same scenes to every policy for the same seed: a trial's draws depend only on
its seed, the object set and the detector.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import mujoco
import numpy as np

from nbv_mj.errors import ConfigError, InputError, NbvError
from nbv_mj.geometry import Intrinsics, look_at, make_pose, on_sphere
from nbv_mj.grasping.detection import VGN, DetectionConfig
from nbv_mj.grasping.network import NARROW_BAND
from nbv_mj.kernels.tsdf import TSDFVolume
from nbv_mj.policies.config import PolicyConfig, SelectionConfig
from nbv_mj.robot.interface import DepthFrame
from nbv_mj.sim.camera import DepthCamera, free_camera_hook
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.objects import ObjectModel
from nbv_mj.sim.scenes.generate import generate_reference
from nbv_mj.sim.scenes.make import SCENE_KINDS
from nbv_mj.sim.scenes.model import Scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import SceneInvariantError, select_target, target_box
from nbv_mj.workspace import GRID_SIZE, WORKSPACE

PROTOCOLS = ("reference", "unfiltered")
DEFAULT_PROTOCOL = "reference"
MAX_DRAWS = 100  # scenes drawn for one trial before a reference run gives up

# The authors' detection: VGN's post-processing with a 3-voxel max filter, their 0.9, every width.
REFERENCE_DETECTION = DetectionConfig(threshold=0.9, nms_window=3, min_width=0.0, max_width=None)
# The policy parameters the authors' code runs with; everything else is Table I either way. Its
# IG rays walk VGN's grid, in which only the truncation band holds values (ig_band).
REFERENCE_POLICY = PolicyConfig(detection=REFERENCE_DETECTION, selection=SelectionConfig(grasp_on_target="tcp"),
                                stopping="reference", ig_band=NARROW_BAND)
REFERENCE_OBJECTS = "vgn:packed/test"  # the paper's Table II set


@dataclass(frozen=True)
class CameraSettings:
    """The simulated wrist camera: intrinsics (None: ours, 640x480, f = 540) and the depth
    quantum in metres (0: none)."""

    intrinsics: Intrinsics | None = None
    depth_quantum: float = 0.0

    def quantised(self, frame: DepthFrame) -> DepthFrame:
        """``frame`` with its depth rounded to ``depth_quantum`` (no-hit pixels stay 0)."""
        if self.depth_quantum <= 0:
            return frame
        depth = np.round(frame.depth / self.depth_quantum) * self.depth_quantum
        return replace(frame, depth=depth.astype(frame.depth.dtype))


# 320x240, vertical field of view 0.96 rad (f = 120 / tan(0.48) = 230.5 px), near 1 cm, far 1 m.
REFERENCE_CAMERA = CameraSettings(Intrinsics.centred(320, 240, fx=120.0 / np.tan(0.48), near=0.01, far=1.0),
                                  depth_quantum=0.001)


@dataclass(frozen=True)
class ValidityCheck:
    """The authors' scene filter: 4 views on a sphere about the workspace's floor centre, a
    fresh TSDF of the fixed workspace cube (its floor 5 cm below the table), VGN with their
    post-processing, and a grasp whose TCP (the point between the fingertips) lies strictly
    inside the target's box."""

    radius: float = 0.6  # m: twice the cube's side
    polar_deg: float = 45.0
    azimuths_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
    floor_offset: float = 0.05
    detection: DetectionConfig = REFERENCE_DETECTION

    def views(self) -> np.ndarray:
        """(4, 4, 4) camera poses (optical frame, world) looking at the workspace's floor centre."""
        centre = np.array([*WORKSPACE.centre[:2], WORKSPACE.lower[2]])
        theta = np.radians(self.polar_deg)
        eyes = [on_sphere(centre, self.radius, theta, p) for p in np.radians(self.azimuths_deg)]
        return np.stack([look_at(eye, centre) for eye in eyes])


def check_protocol(name: str) -> str:
    if name not in PROTOCOLS:
        raise ConfigError(f"unknown protocol {name!r}; use one of {list(PROTOCOLS)}")
    return name


def policy_config(protocol: str, overrides: list[str] | None = None) -> PolicyConfig:
    """The protocol's policy parameters, then the ``--set name=value`` overrides."""
    base = REFERENCE_POLICY if check_protocol(protocol) == "reference" else PolicyConfig()
    return base.with_overrides(list(overrides or []))


def camera_settings(protocol: str) -> CameraSettings:
    return REFERENCE_CAMERA if check_protocol(protocol) == "reference" else CameraSettings()


def default_objects(protocol: str, scene: str) -> str | None:
    """The object set of a run without ``--objects``: the paper's for the reference protocol's
    generated scenes, else None (the scene's own: a scene file's, or ``sim``'s default set)."""
    return REFERENCE_OBJECTS if check_protocol(protocol) == "reference" and scene in SCENE_KINDS else None


def check_scene_source(protocol: str, scene: str) -> None:
    """``reference`` poses the authors' packed scenes or a fixed scene file, never piles."""
    if check_protocol(protocol) == "reference" and scene == "pile":
        raise ConfigError("--protocol reference has no pile scenes (the authors' code poses packed ones); "
                          "use --scene packed, a scene file, or --protocol unfiltered")


_CHECK_CAMERA = "validity_camera"


def reference_world(scene: Scene, models: dict[str, ObjectModel]) -> Simulation:
    """The scene with the reference camera on the wrist and a free camera for the check."""
    return Simulation(scene, models, REFERENCE_CAMERA.intrinsics,
                      extra_hooks=(free_camera_hook(_CHECK_CAMERA, REFERENCE_CAMERA.intrinsics),))


def check_task_frame(check: ValidityCheck = ValidityCheck()) -> np.ndarray:
    """T_base_task of the check's TSDF: the fixed workspace cube, its floor ``floor_offset`` below the table."""
    return make_pose(np.eye(3), np.asarray(WORKSPACE.lower) - [0.0, 0.0, check.floor_offset])


def check_frames(sim: Simulation, check: ValidityCheck = ValidityCheck()) -> list[DepthFrame]:
    """The check's quantised depth frames of a scene built by :func:`reference_world` (the arm
    stays in it), base frame = world."""
    intr = REFERENCE_CAMERA.intrinsics
    m, d = sim.model, mujoco.MjData(sim.model)
    d.qpos[:] = sim.data.qpos
    frames = []
    with DepthCamera(m, _CHECK_CAMERA, intr) as camera:
        for T_world_cam in check.views():
            camera.place(T_world_cam)
            mujoco.mj_forward(m, d)
            frames.append(REFERENCE_CAMERA.quantised(DepthFrame(camera.render_depth(d), intr,
                                                                camera.T_world_cam(d), 0.0)))
    return frames


def check_reconstruction(sim: Simulation, check: ValidityCheck = ValidityCheck()) -> TSDFVolume:
    """The check's fresh TSDF of the workspace cube (:func:`check_task_frame`) from :func:`check_frames`."""
    T_task_base = np.linalg.inv(check_task_frame(check))
    tsdf = TSDFVolume(WORKSPACE.size, GRID_SIZE, device="cpu")
    for frame in check_frames(sim, check):
        tsdf.integrate(frame.depth, frame.intrinsics, T_task_base @ frame.T_base_cam)
    return tsdf


def scene_is_valid(sim: Simulation, target: str, vgn: VGN, check: ValidityCheck = ValidityCheck()) -> bool:
    """The authors' filter on a scene built by :func:`reference_world` (the arm stays in it)."""
    tsdf = check_reconstruction(sim, check)
    grasps = vgn.detect(tsdf.values, tsdf.weights, check_task_frame(check), tsdf.voxel_size, check.detection)
    lo, hi = sim.object_bbox(target)
    return any(bool(np.all(g.T_base_tcp[:3, 3] > lo) and np.all(g.T_base_tcp[:3, 3] < hi)) for g in grasps)


class SceneDrawError(NbvError):
    """A reference trial found no valid scene in its bounded number of draws."""


def draw_seed(trial_seed: int, draw: int) -> int:
    """Generator seed of the ``draw``-th scene drawn for a trial."""
    return int(np.random.SeedSequence([int(trial_seed), int(draw)]).generate_state(1)[0])


@dataclass
class AcceptanceCounter:
    """Accepted and drawn scenes of this process so far."""

    accepted: int = 0
    drawn: int = 0

    @property
    def rate(self) -> float:
        return self.accepted / self.drawn if self.drawn else 0.0


class DrawnScene(NamedTuple):
    """A trial's scene with its models by name, the scenes drawn for it (``draws``) and how many
    of them were drawn again because their target broke an invariant (``redraws``)."""

    scene: Scene
    models: dict[str, ObjectModel]
    draws: int
    redraws: int


def reference_target(sim: Simulation) -> str:
    """A reference scene's target: the least visible object in the initial wrist view, one pixel
    enough.

    Raises:
        SceneInvariantError: nothing in view, or the target's box leaves the workspace.
    """
    with DepthCamera(sim.model, intrinsics=sim.intrinsics) as wrist:
        target = select_target(sim, wrist, min_pixels=1).name
    target_box(sim, target)
    return target


def draw_reference_scene(trial_seed: int, objects: str, vgn: VGN, counter: AcceptanceCounter,
                         max_draws: int = MAX_DRAWS) -> DrawnScene:
    """The first valid scene of a trial's draws.

    The scene carries its target (the least visible object in the initial view, one pixel
    enough), so the episode does not choose another. A scene whose target breaks an invariant
    (nothing in view, its box outside the workspace) is drawn again before the check, and
    counted in ``redraws``.

    Raises:
        SceneDrawError: no valid scene in ``max_draws`` draws (the message gives the acceptance so far).
        InputError: the object set is unknown or broken.
    """
    models = load_object_set(objects)
    by_name = {m.name: m for m in models}
    redraws = 0
    for draw in range(max_draws):
        scene = generate_reference(models, draw_seed(trial_seed, draw), objects)
        counter.drawn += 1
        if not scene.objects:
            continue
        sim = reference_world(scene, by_name)
        try:
            target = reference_target(sim)
        except SceneInvariantError:
            redraws += 1
            continue
        if scene_is_valid(sim, target, vgn):
            counter.accepted += 1
            return DrawnScene(replace(scene, target=target), by_name, draw + 1, redraws)
    raise SceneDrawError(f"--protocol reference: no valid scene for trial seed {trial_seed} in {max_draws} draws "
                   f"(acceptance so far {counter.accepted}/{counter.drawn} = {100 * counter.rate:.1f} %); "
                   "the detector finds no confident grasp on the targets: check --checkpoint and --objects, "
                   "or use --protocol unfiltered")


def check_objects(objects: str) -> None:
    """Fail before any worker starts if the object set cannot be loaded."""
    try:
        load_object_set(objects)
    except InputError as err:
        raise InputError(f"--objects: {err}") from None
