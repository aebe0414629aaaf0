"""One configuration for every policy; its defaults are the paper's Table I."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

from nbv_mj.errors import ConfigError
from nbv_mj.grasping.detection import DetectionConfig

POLICIES = ("nbv", "initial-view", "top-view", "top-trajectory")


@dataclass(frozen=True)
class SelectionConfig:
    """Which detected grasps may be executed (none of this is in the paper)."""

    # which grasps are on the target: "fingertips" (ours: both fingertips within the box +-
    # bbox_margin) or "tcp" (the authors' code: the point between the fingertips strictly
    # inside the box)
    grasp_on_target: str = "fingertips"
    bbox_margin: float = 0.01  # m: fingertips may lie this far outside the target box
    # deg: where neither finger order of a candidate can be executed (no motion plan or, with
    # the hand check on, a hand in the map), the same contacts are tried with the approach
    # turned this much towards straight down, about the closing axis
    # (docs/results/README.md, "When the best grasp on the target cannot be reached"; empty = off)
    steeper_approaches_deg: tuple[float, ...] = (15.0, 30.0)
    # m: > 0 refuses grasps whose open hand would enter an object observed in the TSDF deeper
    # than this on the approach or on the joint path to the pre-grasp (the paper's grasp
    # selection ignores collisions; 0 = off)
    map_collision_depth: float = 0.0
    # with the hand check on, space the TSDF has not observed blocks the hand as well
    map_unknown_blocks: bool = False

    def __post_init__(self) -> None:
        if self.grasp_on_target not in ("fingertips", "tcp"):
            raise ConfigError(f"grasp_on_target must be 'fingertips' or 'tcp', got {self.grasp_on_target!r}")
        if not self.map_collision_depth >= 0.0:
            raise ConfigError(f"map_collision_depth must be >= 0 m (0 = off), got {self.map_collision_depth}")
        if not all(0.0 < a <= 90.0 for a in self.steeper_approaches_deg):
            raise ConfigError(f"steeper_approaches_deg must lie in (0, 90] degrees (empty = off), "
                              f"got {self.steeper_approaches_deg}")


@dataclass(frozen=True)
class PolicyConfig:
    """Parameters of the closed-loop policy and its baselines (paper Table I unless noted)."""

    tsdf_size: float = 0.3  # l, metres
    tsdf_resolution: int = 40  # N voxels per side
    task_floor_offset: float = 0.05  # the cube's floor lies this far below the box (paper's code)
    view_thetas_deg: tuple[float, ...] = (15.0, 30.0)  # 2 x 8 = 16 view candidates
    view_azimuths: int = 8
    min_view_distance: float = 0.3  # sphere radius = 0.5 * box height + this
    policy_rate: float = 4.0  # Hz
    max_updates: int = 80  # T_max
    min_gain: float = 10.0  # G_min
    window: int = 12  # T
    quality_threshold: float = 0.9  # epsilon_mu: the stable-grasp test on the moving average
    # VGN grasps below this smoothed quality are not candidates (not in Table I). Chosen for the
    # shipped weights on training-object scenes: the lowest threshold whose top-view failure
    # rate, in whole per cent as the paper gives it, is within the paper's Table II (<= 4 %);
    # docs/results/README.md, "Detection threshold".
    detection_threshold: float = 0.7
    # VGN's non-maximum suppression window for the candidates (voxels, odd; VGN's 5). 1 = off:
    # every voxel above the threshold is a candidate, so a target maximum without a motion plan
    # gives way to its neighbours. Measured: off doubles top-view's failure rate at 0.7 on the
    # threshold scenes, with no more successes (docs/results/README.md, "Detection threshold").
    nms_window: int = 5
    # drop candidates whose predicted width is outside the hand's 1-8 cm (ours; the authors'
    # code keeps every width and opens the hand fully)
    width_filter: bool = True
    # which grasps are on the target: "fingertips" (ours: both fingertips within the box +-
    # bbox_margin) or "tcp" (the authors' code: the point between the fingertips strictly
    # inside the box)
    grasp_on_target: str = "fingertips"
    # the stop tests: "paper" (Sec. III-C as written: after each integration, the smoothed
    # quality's moving average, the gain test once T updates have run) or "reference" (the
    # authors' code: before each integration, the masked quality non-zero in all T updates with
    # mean > quality_threshold; the gain test once more than T views were taken)
    stopping: str = "paper"
    # deg: where neither finger order of a candidate can be executed (no motion plan or, with
    # the hand check on, a hand in the map), the same contacts are tried with the approach
    # turned this much towards straight down, about the closing axis (not in the paper;
    # docs/results/README.md, "When the best grasp on the target cannot be reached"; empty = off)
    steeper_approaches_deg: tuple[float, ...] = (15.0, 30.0)
    # m: > 0 refuses grasps whose open hand would enter an object observed in the TSDF deeper
    # than this on the approach or on the joint path to the pre-grasp (not in the paper, whose
    # grasp selection ignores collisions; 0 = off)
    map_collision_depth: float = 0.0
    # with the hand check on, space the TSDF has not observed blocks the hand as well
    map_unknown_blocks: bool = False
    quality_sigma: float = 1.0  # voxels, Gaussian smoothing of VGN's quality (VGN's post-processing)
    bbox_margin: float = 0.01  # m: fingertips may lie this far outside the target box (not in the paper)
    linear_velocity: float = 0.05  # m/s
    control_rate: float = 30.0  # Hz (camera rate)
    ig_downsample: float = 10.0  # rays on a grid 1/10 of the camera resolution (paper's code)
    ig_max_range: float = 1.0  # metres along each ray
    arrival_tolerance: float = 0.01  # m, baselines reach the top view within this
    max_search_time: float = 60.0  # s of simulated time, a safety net above T_max
    device: str = "cpu"  # Warp/torch device for the TSDF, IG and VGN

    def __post_init__(self) -> None:
        if self.policy_rate <= 0 or self.policy_rate > self.control_rate:
            raise ConfigError(f"policy_rate must be in (0, control_rate={self.control_rate}] Hz, got {self.policy_rate}")
        if self.window < 1 or self.max_updates < 1:
            raise ConfigError(f"window and max_updates must be >= 1, got {self.window}, {self.max_updates}")
        if self.stopping not in ("paper", "reference"):
            raise ConfigError(f"stopping must be 'paper' or 'reference', got {self.stopping!r}")
        if self.nms_window < 1 or self.nms_window % 2 == 0:
            raise ConfigError(f"nms_window must be an odd number of voxels >= 1 (1 = off), got {self.nms_window}")
        self.selection  # noqa: B018 - built once here to validate its fields
        for name in ("quality_threshold", "detection_threshold"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ConfigError(f"{name} must lie in (0, 1), got {getattr(self, name)}")
        if self.tsdf_resolution < 8 or self.tsdf_size <= 0:
            raise ConfigError(f"invalid TSDF size {self.tsdf_size} m / resolution {self.tsdf_resolution}")

    @property
    def voxel_size(self) -> float:
        return self.tsdf_size / self.tsdf_resolution

    @property
    def detection(self) -> DetectionConfig:
        """VGN's post-processing with this config's threshold, smoothing, NMS and width filter."""
        widths = {} if self.width_filter else {"min_width": 0.0, "max_width": float("inf")}
        return DetectionConfig(threshold=self.detection_threshold, sigma=self.quality_sigma,
                               nms_window=self.nms_window, **widths)

    @property
    def selection(self) -> SelectionConfig:
        return SelectionConfig(self.grasp_on_target, self.bbox_margin, self.steeper_approaches_deg,
                               self.map_collision_depth, self.map_unknown_blocks)

    def with_overrides(self, assignments: list[str]) -> PolicyConfig:
        """Apply ``name=value`` strings (the CLI's ``--set``), converting to each field's type."""
        types = {f.name: f.type for f in fields(self)}
        changes = {}
        for item in assignments:
            if "=" not in item:
                raise ConfigError(f"--set expects name=value, got {item!r}")
            name, raw = (s.strip() for s in item.split("=", 1))
            if name not in types:
                raise ConfigError(f"unknown parameter {name!r}; valid: {sorted(types)}")
            changes[name] = _convert(name, raw, getattr(self, name))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _convert(name: str, raw: str, current):
    try:
        if isinstance(current, bool):
            if raw.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return raw.lower() in ("true", "1")
        if isinstance(current, int):
            return int(raw)
        if isinstance(current, float):
            return float(raw)
        if isinstance(current, tuple):
            return tuple(float(x) for x in raw.split(",") if x.strip())
        return raw
    except ValueError:
        raise ConfigError(f"--set {name}={raw!r}: expected {type(current).__name__}, like {current!r}") from None
