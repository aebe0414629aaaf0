"""What a checkpoint's outputs mean: the points where VGN-family checkpoints differ.

Two networks of the same architecture can read and write different things. Every checkpoint
records its :class:`Conventions` (``"conventions"`` in the file); detection and calibration
apply them, so the same code runs the project's weights and the authors' (VGN's
``vgn_conv.pth``, imported with ``nbv-mj import-vgn``). A checkpoint written before the record
existed reads as :data:`OURS`.

The fields, and the two families' values (:data:`OURS`, :data:`AUTHORS_VGN`):

* ``input_mapping``: the network input (:func:`~nbv_mj.grasping.network.tsdf_to_network_input`):
  ``"observed"`` (ours) or ``"narrow_band"`` (VGN's Open3D grid).
* ``quaternion_order`` and ``width_unit``: how the rotation and width heads are read. Both
  families write ``"xyzw"`` and ``"voxel"``; they are recorded so that a checkpoint of another
  order or unit is refused by name instead of being misread.
* ``approach_turn``: degrees about the approach axis from the network's grasp frame to the TCP
  frame (``R_task_tcp = R_net @ R_z(turn)``). Ours: 0 (the network predicts the TCP frame,
  closing along x). VGN's frame closes along y: +90.
* ``tcp_offset``: metres along the approach from the network's grasp point to the TCP. Ours: 0
  (the TCP, between the fingertips). VGN's grasp point is the finger base, 0.065 m from the
  hand frame, whose TCP is 0.1034 m out: 0.0384.
* ``voxel_position``: where voxel ``i``'s grasp point lies: ``"centre"`` ``(i + 0.5) * s``
  (ours) or ``"corner"`` ``i * s`` (VGN's detection; its labels sit at ``round(p / s)``).
* ``mask``: which voxels post-processing keeps: ``"at_or_behind_surface"`` (ours, the TCP at
  the surface or inside; :func:`~nbv_mj.grasping.postprocess.surface_mask`) or
  ``"in_front_of_surface"`` (VGN's, the finger base in free space before the surface).
* ``quality_logit_offset``: added to the logit of the smoothed quality, referring it to another
  share of positive labels than the balanced training's (:mod:`nbv_mj.grasping.score_prior`).
  0 for both families unless ``nbv-mj shift-prior`` wrote it. Records written before it existed
  read as 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Literal, get_args

import numpy as np
from scipy.spatial.transform import Rotation

from nbv_mj.errors import InputError
from nbv_mj.grasping.network import INPUT_MAPPINGS, QUATERNION_ORDER, InputMapping

VoxelPosition = Literal["centre", "corner"]
MaskRule = Literal["at_or_behind_surface", "in_front_of_surface"]
_CHOICES: dict[str, tuple[str, ...]] = {
    "input_mapping": tuple(INPUT_MAPPINGS),
    "quaternion_order": (QUATERNION_ORDER,),  # the one order this code decodes
    "width_unit": ("voxel",),  # the one unit this code decodes
    "voxel_position": get_args(VoxelPosition),
    "mask": get_args(MaskRule),
}
_VOXEL_OFFSET: dict[str, float] = {"centre": 0.5, "corner": 0.0}


@dataclass(frozen=True)
class Conventions:
    """How to turn one checkpoint's outputs at a voxel into a TCP grasp (see the module docstring)."""

    input_mapping: InputMapping = "observed"
    quaternion_order: str = QUATERNION_ORDER
    width_unit: str = "voxel"
    approach_turn: float = 0.0
    tcp_offset: float = 0.0
    voxel_position: VoxelPosition = "centre"
    mask: MaskRule = "at_or_behind_surface"
    quality_logit_offset: float = 0.0

    def __post_init__(self) -> None:
        for name, choices in _CHOICES.items():
            if getattr(self, name) not in choices:
                raise InputError(f"checkpoint conventions: {name} {getattr(self, name)!r} is not one this "
                                 f"code reads ({', '.join(choices)})")
        for name in ("approach_turn", "tcp_offset", "quality_logit_offset"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"checkpoint conventions: {name} must be a finite number, got {value!r}")

    def record(self) -> dict:
        """The JSON-like record a checkpoint stores."""
        return asdict(self)

    @classmethod
    def from_record(cls, record: object, source: str) -> Conventions:
        """The conventions a checkpoint's record states; :class:`InputError` naming ``source`` for a
        record that is not a dict of exactly these fields."""
        names = {f.name for f in fields(cls)}
        if isinstance(record, dict) and set(record) == names - {"quality_logit_offset"}:
            record = {**record, "quality_logit_offset": 0.0}  # written before the field existed
        if not isinstance(record, dict) or set(record) != names:
            got = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise InputError(f"{source} has a conventions record {got} but needs the fields {sorted(names)}; "
                             "re-import or re-save the checkpoint with this code")
        try:
            return cls(**record)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from exc

    def turn(self) -> np.ndarray:
        """``R_z(approach_turn)``: the network's grasp frame to the TCP frame."""
        return Rotation.from_euler("z", self.approach_turn, degrees=True).as_matrix()

    def tcp_poses(self, voxels: np.ndarray, quaternions: np.ndarray, voxel_size: float) -> np.ndarray:
        """``(N, 4, 4)`` TCP poses in the task frame of the network's grasps at ``(N, 3)`` voxels with
        ``(N, 4)`` unit quaternions (the network's order)."""
        T = np.tile(np.eye(4), (len(voxels), 1, 1))
        if not len(voxels):
            return T
        R = Rotation.from_quat(np.asarray(quaternions, np.float64)).as_matrix()
        if self.approach_turn:
            R = R @ self.turn()
        T[:, :3, :3] = R
        T[:, :3, 3] = (np.asarray(voxels) + _VOXEL_OFFSET[self.voxel_position]) * voxel_size
        if self.tcp_offset:
            T[:, :3, 3] += self.tcp_offset * R[:, :, 2]
        return T

    def label_positions(self, positions: np.ndarray, quaternions: np.ndarray, voxel_size: float) -> np.ndarray:
        """Grid coordinates (voxel units) of TCP grasps at task-frame ``positions`` (metres) with
        ``R_task_tcp`` as xyzw ``quaternions``, such that their ``floor`` is the voxel whose output
        the network gives for that grasp (the inverse of :meth:`tcp_poses`' position)."""
        points = np.asarray(positions)  # in its own dtype: ours stays bit-identical to p / s
        if self.tcp_offset and len(points):
            approach = Rotation.from_quat(np.asarray(quaternions, np.float64)).as_matrix()[:, :, 2]
            points = points - (self.tcp_offset * approach).astype(points.dtype)
        # floor(p / s + 0.5 - offset): the centre rule floors, the corner rule rounds.
        shift = 0.5 - _VOXEL_OFFSET[self.voxel_position]
        grid = points / voxel_size
        return grid + shift if shift else grid


OURS = Conventions()
# VGN's (ethz-asl/vgn, as active_grasp loads it): facts from its code, listed in
# ../shared/weights/vgn/README.md. 0.0384 = our TCP (0.1034 m) - VGN's grasp point (0.065 m).
AUTHORS_VGN = Conventions(input_mapping="narrow_band", approach_turn=90.0, tcp_offset=0.0384,
                          voxel_position="corner", mask="in_front_of_surface")


def conventions_for(input_mapping: InputMapping) -> Conventions:
    """Ours, for a network trained on ``input_mapping``'s input."""
    return Conventions(input_mapping=input_mapping)
