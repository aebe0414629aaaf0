"""One configuration for every policy: Table I at the top level, the detector, the camera
controller and grasp selection as nested configs, each with the paper's or today's defaults.

String modes are ``Literal[...]`` fields, checked from the annotations, and ``--set`` names a
nested field with a dot, ``--set detection.threshold=0.8``: both by :mod:`nbv_mj.configs`, the
engine every config shares.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from nbv_mj import configs
from nbv_mj.configs import check_literals
from nbv_mj.errors import ConfigError
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.planning.controller import ControllerConfig
from nbv_mj.workspace import GRID_SIZE

POLICIES = ("nbv", "initial-view", "top-view", "top-trajectory")


def check_policy(name: str) -> str:
    """``name`` if it is one of :data:`POLICIES`, else a one-line :class:`ConfigError`."""
    if name not in POLICIES:
        raise ConfigError(f"unknown policy {name!r}; choose one of {list(POLICIES)}")
    return name


@dataclass(frozen=True)
class SelectionConfig:
    """Which detected grasps may be executed (none of this is in the paper)."""

    # which grasps are on the target: "fingertips" (ours: both fingertips within the box +-
    # bbox_margin) or "tcp" (the authors' code: the point between the fingertips strictly
    # inside the box)
    grasp_on_target: Literal["fingertips", "tcp"] = "fingertips"
    bbox_margin: float = 0.01  # m: fingertips may lie this far outside the target box
    # deg: where neither finger order of a candidate can be executed (no motion plan or, with
    # the hand check on, a hand in the map on the way), the same contacts are tried with the approach
    # turned this much towards straight down, about the closing axis
    # (docs/results/README.md, "When the best grasp on the target cannot be reached"; empty = off)
    steeper_approaches_deg: tuple[float, ...] = (15.0, 30.0)
    # m: > 0 refuses grasps whose open hand would enter an object observed in the TSDF deeper
    # than this on the joint path to the pre-grasp, the pre-grasp included (the paper's grasp
    # selection ignores collisions; the authors' planner avoided the map on that path). 0 = off.
    # Checking the straight approach too lowered SR (docs/protocol.md, "No motion plan, and the
    # hand check").
    map_collision_depth: float = 0.015
    # m: > 0 refuses grasps whose arm or open hand would reach deeper than this below the table
    # top at a pose of the straight approach: the servos would push the hand into the table and
    # jam (docs/protocol.md, "The table check"). 1 mm, the true scene's pre-grasp check. 0 = off.
    table_depth: float = 0.001

    def __post_init__(self) -> None:
        check_literals(self)
        for name in ("map_collision_depth", "table_depth"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"{name} must be >= 0 m (0 = off), got {getattr(self, name)}")
        if not all(0.0 < a <= 90.0 for a in self.steeper_approaches_deg):
            raise ConfigError(f"steeper_approaches_deg must lie in (0, 90] degrees (empty = off), "
                              f"got {self.steeper_approaches_deg}")


# VGN's post-processing as the policies run it: VGN's smoothing (sigma = 1 voxel), mask and
# 5-voxel NMS, the 1-8 cm width filter (ours; the authors' code keeps every width and opens the
# hand fully: min_width = 0, max_width = None), and a lower threshold than VGN's 0.9: grasps
# below 0.6 smoothed quality are not candidates. 0.6 is chosen for the shipped weights by the
# rule of docs/results/README.md, "Detection threshold": the highest top-view SR on 100 scenes of
# the weights' training objects, the higher threshold on a tie (0.5 and 0.6 tie at 90.7 %; 0.8
# reaches 85.6 %). An abort and a failed grasp both cost a trial its success.
DETECTION = DetectionConfig(threshold=0.6)


@dataclass(frozen=True)
class PolicyConfig:
    """Parameters of the closed-loop policy and its baselines (paper Table I first)."""

    # Table I (its linear velocity, 5 cm/s, is controller.max_linear_velocity)
    tsdf_size: float = 0.3  # l, metres
    tsdf_resolution: int = GRID_SIZE  # N voxels per side: VGN reads this grid and no other
    view_thetas_deg: tuple[float, ...] = (15.0, 30.0)  # 2 x 8 = 16 view candidates
    view_azimuths: int = 8
    policy_rate: float = 4.0  # Hz
    max_updates: int = 80  # T_max
    min_gain: float = 10.0  # G_min
    window: int = 12  # T
    quality_threshold: float = 0.9  # epsilon_mu: the stable-grasp test on the moving average
    # not in Table I
    task_floor_offset: float = 0.05  # the cube's floor lies this far below the box (paper's code)
    min_view_distance: float = 0.3  # sphere radius = 0.5 * box height + this
    ig_downsample: float = 10.0  # rays on a grid 1/10 of the camera resolution (paper's code)
    ig_max_range: float = 1.0  # metres along each ray
    # The IG rays read voxels with |value| >= ig_band as empty, like unknown space: None (ours)
    # keeps every fused voxel; 0.98 is the authors' reading (their rays walk VGN's grid, where
    # only the truncation band holds values), so rays from observed free space count the rear side
    ig_band: float | None = None
    # the stop tests: "paper" (Sec. III-C as written: after each integration, the smoothed
    # quality's moving average, the gain test once T updates have run) or "reference" (the
    # authors' code: before each integration, the masked quality non-zero in all T updates with
    # mean > quality_threshold; the gain test once more than T views were taken)
    stopping: Literal["paper", "reference"] = "paper"
    top_view_tolerance: float = 0.01  # m: the baselines are at the top view within this
    max_search_time: float = 60.0  # s of simulated time, a safety net above T_max
    device: str = "cpu"  # Warp/torch device for the TSDF, IG and VGN
    detection: DetectionConfig = DETECTION
    controller: ControllerConfig = ControllerConfig()
    selection: SelectionConfig = SelectionConfig()

    def __post_init__(self) -> None:
        check_literals(self)
        for name, cls in (("detection", DetectionConfig), ("controller", ControllerConfig),
                          ("selection", SelectionConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"PolicyConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        rate = self.controller.control_rate
        if self.policy_rate <= 0 or self.policy_rate > rate:
            raise ConfigError(f"policy_rate must be in (0, controller.control_rate={rate}] Hz, got {self.policy_rate}")
        if self.window < 1 or self.max_updates < 1:
            raise ConfigError(f"window and max_updates must be >= 1, got {self.window}, {self.max_updates}")
        if not 0.0 < self.quality_threshold < 1.0:
            raise ConfigError(f"quality_threshold must lie in (0, 1), got {self.quality_threshold}")
        if self.ig_band is not None and not self.ig_band > 0:
            raise ConfigError(f"ig_band must be > 0 (or None: every fused voxel), got {self.ig_band}")
        if self.tsdf_resolution != GRID_SIZE:
            raise ConfigError(f"tsdf_resolution must be {GRID_SIZE} (the grid VGN reads), got {self.tsdf_resolution}")
        if self.tsdf_size <= 0:
            raise ConfigError(f"tsdf_size must be > 0 m, got {self.tsdf_size}")

    @property
    def voxel_size(self) -> float:
        return self.tsdf_size / self.tsdf_resolution

    def with_overrides(self, assignments: list[str]) -> PolicyConfig:
        """Apply ``name=value`` strings (the CLI's ``--set``; ``group.name`` for a nested field)."""
        return configs.with_overrides(self, assignments)

    def to_dict(self) -> dict:
        """The nested dict of every field (results headers keep it as the run's ``config``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> PolicyConfig:
        """The config :meth:`to_dict` (or its JSON round trip: lists for tuples) gave."""
        return configs.from_dict(cls, values)


def parameter_names(config: Any = PolicyConfig()) -> list[str]:
    """Every name ``--set`` accepts, nested ones dotted, sorted."""
    return configs.parameter_names(config)
