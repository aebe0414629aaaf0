"""Graspable object models: loading named sets or folders, and adding objects to an MjSpec.

An object is a rigid body made of convex collision parts (MuJoCo collides every mesh geom as
its convex hull, so concave shapes must arrive already decomposed) plus an optional visual mesh.
Two folder layouts are understood:

- the generated set (``assets/objects/{train,test}``): a ``manifest.json`` listing each object's
  visual mesh, collision parts and precomputed mass properties (see ``object_generator``);
- the VGN layout: ``NAME.urdf`` + ``NAME_visual.obj`` + ``NAME_collision.obj`` (see
  ``vgn_import``).

Object frame: the frame the mesh vertices are expressed in. Generated objects stand upright with
their base at z = 0 and their axis on z; imported objects keep the frame of their files.

Scale: ``add_object(scale=s)`` scales the geometry by ``s`` about the object-frame origin at
constant density, so the mass becomes ``mass * s**3`` and the inertia ``inertia * s**5``
(``ObjectModel.mass_at``). ``mass`` is the value from the file, which holds at scale 1.
"""

from __future__ import annotations

import colorsys
import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from nbv_mj.errors import InputError
from nbv_mj.paths import asset_path
from nbv_mj.sim.object_split import parse_part, select_part

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "nbv_mj-objects/1"
GENERATED_SETS = ("train", "test")
# VGN's object sets by name, under ``shared_objects_root()`` (never copied into the repository):
# ``vgn:packed/test`` is the paper's Table II set. The older names stay as aliases.
SHARED_SETS = {"vgn:packed/test": ("vgn", "packed", "test"), "vgn:packed/train": ("vgn", "packed", "train"),
               "vgn:pile/train": ("vgn", "pile", "train"),
               "vgn-packed": ("vgn", "packed", "train"), "vgn-pile": ("vgn", "pile", "train")}
SHARED_PREFIX = "vgn:"
SHARED_ENV = "NBV_MJ_SHARED_OBJECTS"
# A part counts as convex when its volume fills this fraction of its hull (hull = what MuJoCo
# collides anyway, so a 3 % overfill costs less than a decomposition).
CONVEX_FILL = 0.97


@dataclass(frozen=True)
class ObjectModel:
    """One rigid object, everything at scale 1 in the object frame.

    Attributes:
        name: unique name within its set.
        visual_mesh: detailed mesh for rendering, or None when the source has none.
        collision_meshes: convex parts, each an OBJ file (MuJoCo uses its convex hull).
        mass: kg at scale 1.
        com: centre of mass (m).
        inertia: inertia about ``com`` in the object frame, (ixx, iyy, izz, ixy, ixz, iyz),
            kg m^2, MuJoCo ``fullinertia`` order.
        aabb_min, aabb_max: axis-aligned bounds of the collision parts (m).
        radius_xy: largest horizontal distance of a collision vertex from the z axis (m): the
            footprint radius under any yaw.
        category: e.g. "box", "mug", or "vgn" for imported objects.
        mesh_scale: per-axis scale applied to the mesh files (from a URDF ``scale``); the other
            geometric fields already include it.
        source: the folder the object was loaded from.
    """

    name: str
    visual_mesh: Path | None
    collision_meshes: tuple[Path, ...]
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]
    aabb_min: tuple[float, float, float]
    aabb_max: tuple[float, float, float]
    radius_xy: float
    category: str = "unknown"
    mesh_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    source: str = ""

    def bounds(self, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """(min_xyz, max_xyz) of the collision geometry at ``scale``, object frame (m).

        An upright object rests on a plane at height h when its origin is at
        ``h - bounds(scale)[0][2]``.
        """
        s = _check_scale(scale)
        return np.asarray(self.aabb_min) * s, np.asarray(self.aabb_max) * s

    def footprint_radius(self, scale: float = 1.0) -> float:
        """Radius (m) of the vertical cylinder about the object z axis holding it at ``scale``."""
        return self.radius_xy * _check_scale(scale)

    def mass_at(self, scale: float = 1.0) -> float:
        """Mass (kg) at ``scale`` (constant density)."""
        return self.mass * _check_scale(scale) ** 3


@dataclass(frozen=True)
class ContactParams:
    """Contact settings of object collision geoms (MuJoCo units).

    condim 4 adds torsional friction, which keeps a pinched object from spinning about the
    finger axis. ``solref[0]`` is below the usual 2 * timestep on purpose: MuJoCo clamps it to
    2 * timestep (``refsafe``), so contacts are as stiff as the step allows, which small, light
    objects need to avoid visible sinking.
    """

    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: int = 4
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    margin: float = 0.0


# ---------------------------------------------------------------------------------------------
# Geometry helpers shared by the generator and the importer.


def is_convex_enough(mesh: trimesh.Trimesh) -> bool:
    """True when MuJoCo's convex hull of ``mesh`` is a faithful stand-in for it.

    A closed mesh must fill at least ``CONVEX_FILL`` of its hull's volume. An open mesh (for
    example a hull whose faces were split unevenly) has no volume, so instead no vertex may lie
    deeper inside the hull than 2 % of the hull's largest extent.
    """
    if mesh.is_convex:
        return True
    try:
        hull = mesh.convex_hull
    except Exception:  # qhull fails on flat or degenerate input
        return False
    if hull.volume <= 0:
        return False
    if mesh.is_watertight and mesh.is_winding_consistent:
        return mesh.volume / hull.volume >= CONVEX_FILL
    offsets = np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])
    depth = -(np.asarray(mesh.vertices) @ hull.face_normals.T - offsets).max(axis=1)
    return float(depth.max()) <= 0.02 * float(hull.extents.max())


def decompose(mesh: trimesh.Trimesh, max_parts: int = 16, threshold: float = 0.05,
              seed: int = 0) -> list[trimesh.Trimesh]:
    """Convex parts of ``mesh`` from CoACD.

    Hulls are not decimated: decimation shrinks round parts (a bottle lost 8 % of its volume),
    and the undecimated hulls of the generated set stay below a few hundred vertices.

    Args:
        mesh: mesh to decompose; watertight input skips CoACD's remeshing step, which keeps
            thin walls (cups, bowls) faithful.
        max_parts: upper bound on the number of parts (CoACD merges down to it).
        threshold: CoACD concavity threshold; 0.05 keeps thin-walled objects within about 16
            parts.
        seed: CoACD's random seed; the output is deterministic for a given seed and input.
    """
    import coacd  # imported lazily: loading a committed or cached set never needs it

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)),
        threshold=threshold, max_convex_hull=max_parts,
        preprocess_mode="off" if mesh.is_watertight else "auto",
        resolution=1000, seed=seed,
    )
    return [trimesh.Trimesh(np.asarray(v), np.asarray(f), process=True) for v, f in parts]


def round_mesh(mesh: trimesh.Trimesh, decimals: int = 5) -> trimesh.Trimesh:
    """Copy of ``mesh`` with vertices rounded as ``write_obj`` writes them (10 um by default).

    Computing mass properties on the rounded copy makes them reproducible from the files.
    """
    v = np.round(np.asarray(mesh.vertices, float), decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    return trimesh.Trimesh(v, np.asarray(mesh.faces), process=False)


def write_obj(path: Path, mesh: trimesh.Trimesh, decimals: int = 5) -> None:
    """Write ``mesh`` as a minimal OBJ (vertices and triangles only) with fixed formatting, so
    the same mesh always gives the same bytes."""
    v = np.round(np.asarray(mesh.vertices, float), decimals) + 0.0
    lines = [f"v {x:.{decimals}f} {y:.{decimals}f} {z:.{decimals}f}" for x, y, z in v]
    lines += [f"f {a} {b} {c}" for a, b, c in np.asarray(mesh.faces, int) + 1]
    Path(path).write_text("\n".join(lines) + "\n")


def mass_summary(parts: Sequence[trimesh.Trimesh], mass: float) -> dict:
    """Mass properties and bounds of a body made of ``parts`` with total ``mass``.

    The parts are treated as one solid of uniform density (overlaps between parts count twice,
    a small error for hull decompositions).

    Returns:
        dict with "com" (3,), "inertia" (6, fullinertia order, about com), "aabb_min",
        "aabb_max", "radius_xy" and "volume" (m^3), as plain floats.
    """
    solid = trimesh.util.concatenate(list(parts))
    props = solid.mass_properties  # density 1: "mass" is the volume
    volume = float(props["volume"])
    if not np.isfinite(volume) or volume <= 0:
        raise InputError("collision parts enclose no volume; the meshes must be closed solids")
    inertia = np.asarray(props["inertia"]) * (mass / volume)
    verts = np.asarray(solid.vertices)
    return {
        "volume": volume,
        "com": [float(x) for x in props["center_mass"]],
        "inertia": [float(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2),
                                                      (1, 2))],
        "aabb_min": [float(x) for x in verts.min(0)],
        "aabb_max": [float(x) for x in verts.max(0)],
        "radius_xy": float(np.linalg.norm(verts[:, :2], axis=1).max()),
    }


# ---------------------------------------------------------------------------------------------
# Loading sets.


def shared_objects_root() -> Path:
    """Folder holding shared external object sets: ``$NBV_MJ_SHARED_OBJECTS`` if set, else
    ``<repo>/../shared/objects``."""
    env = os.environ.get(SHARED_ENV)
    if env:
        return Path(env).expanduser()
    return Path(__file__).resolve().parents[2].parent / "shared" / "objects"


def set_names() -> tuple[str, ...]:
    """Names ``load_object_set`` accepts besides a folder path."""
    return GENERATED_SETS + tuple(SHARED_SETS)


def load_object_set(name_or_dir: str | os.PathLike = "train") -> list[ObjectModel]:
    """Objects of a named set or of a folder.

    Args:
        name_or_dir: "train" / "test" (the committed generated set), "vgn:packed/test",
            "vgn:packed/train" or "vgn:pile/train" (VGN's objects under
            ``shared_objects_root()/vgn``; "vgn-packed" / "vgn-pile" are aliases of the train
            sets), or a folder holding either a generated set (``manifest.json``) or VGN-layout
            URDFs; any of these with ``@fit`` or ``@heldout`` appended names one part of a fixed
            split by object (:mod:`nbv_mj.sim.object_split`).

    Returns:
        The objects sorted by name.

    Raises:
        InputError: unknown name, missing folder, folder without valid objects, or a broken
            manifest / URDF / mesh (the message names the file).
    """
    key = str(name_or_dir)
    base, part = parse_part(key)
    if part is not None:  # a fixed split by object (nbv_mj.sim.object_split)
        return select_part(load_object_set(base), part, key)
    if key in GENERATED_SETS:
        return load_folder(asset_path("objects", key))
    if key in SHARED_SETS:
        folder = shared_objects_root().joinpath(*SHARED_SETS[key])
        if not folder.is_dir():
            raise InputError(
                f"object set {key!r} expects the folder {folder}, which does not exist; set "
                f"{SHARED_ENV} to the folder holding vgn/packed and vgn/pile, or pass a folder")
        return load_folder(folder)
    if key.startswith(SHARED_PREFIX):  # a name, not a folder: never looked up on disk
        raise InputError(f"unknown object set {key!r}: the VGN sets are "
                         f"{', '.join(n for n in SHARED_SETS if n.startswith(SHARED_PREFIX))}")
    folder = Path(key).expanduser()
    if folder.is_dir():
        return load_folder(folder)
    raise InputError(
        f"unknown object set {key!r}: use one of {', '.join(set_names())} or an existing folder")


def load_folder(folder: Path) -> list[ObjectModel]:
    """Objects of ``folder``, auto-detecting a generated set or the VGN layout."""
    # Imported here: vgn_import builds ObjectModels, so it imports this module.
    from nbv_mj.sim import vgn_import

    folder = Path(folder)
    if (folder / MANIFEST_NAME).is_file():
        objects = _load_manifest(folder / MANIFEST_NAME)
    elif any(folder.glob("*.urdf")):
        objects = vgn_import.load_vgn_folder(folder)
    else:
        hint = sorted(p.name for p in folder.iterdir()
                      if p.is_dir() and (any(p.glob("*.urdf")) or (p / MANIFEST_NAME).is_file()))
        raise InputError(
            f"object folder {folder} has no valid meshes: expected {MANIFEST_NAME} (generated "
            "set) or NAME.urdf with NAME_collision.obj (VGN layout)"
            + (f"; its subfolders {hint} have objects" if hint else ""))
    if not objects:
        raise InputError(f"object folder {folder} lists no objects")
    return sorted(objects, key=lambda o: o.name)


def _load_manifest(path: Path) -> list[ObjectModel]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"object manifest {path} is unreadable: {e}") from e
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise InputError(f"object manifest {path} is not in format {MANIFEST_FORMAT!r}; "
                         "regenerate it with nbv_mj.sim.object_generator")
    folder = path.parent
    objects = []
    for i, entry in enumerate(data.get("objects", [])):
        try:
            visual = folder / entry["visual"]
            parts = tuple(folder / p for p in entry["collision"])
            obj = ObjectModel(
                name=str(entry["name"]), visual_mesh=visual, collision_meshes=parts,
                mass=float(entry["mass"]), com=_vec(entry["com"], 3),
                inertia=_vec(entry["inertia"], 6), aabb_min=_vec(entry["aabb_min"], 3),
                aabb_max=_vec(entry["aabb_max"], 3), radius_xy=float(entry["radius_xy"]),
                category=str(entry.get("category", "unknown")), source=str(folder))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"object manifest {path}: entry {i} is malformed ({e!r})") from e
        missing = [p.name for p in (visual, *parts) if not p.is_file()]
        if not parts or missing or not obj.mass > 0:
            raise InputError(f"object manifest {path}: object {obj.name!r} has missing mesh "
                             f"files {missing} or no collision parts or mass <= 0")
        objects.append(obj)
    return objects


def _vec(values, n: int) -> tuple[float, ...]:
    out = tuple(float(x) for x in values)
    if len(out) != n or not all(np.isfinite(out)):
        raise ValueError(f"expected {n} finite numbers, got {values!r}")
    return out


# ---------------------------------------------------------------------------------------------
# Adding to a MuJoCo spec.


def add_object(spec: mujoco.MjSpec, model: ObjectModel, body_name: str,
               pos: Sequence[float] = (0.0, 0.0, 0.0),
               quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0), scale: float = 1.0,
               rgba: Sequence[float] | None = None, visual: bool = False,
               contact: ContactParams = ContactParams()) -> mujoco.MjsBody:
    """Add ``model`` as a free body named ``body_name`` to ``spec.worldbody``.

    Each collision part becomes a mesh geom in group 0 (collides, and is what depth and
    segmentation renders show, so the camera sees what the gripper touches). With ``visual``,
    the visual mesh is added as a group-1 geom that neither collides nor adds mass. Mesh assets
    are shared by every body that uses the same part at the same scale.

    Args:
        spec: spec to extend.
        model: the object.
        body_name: body name, used as the object id (segmentation, targets); geoms are named
            ``{body_name}_c{i:02d}`` / ``{body_name}_visual``, the joint ``{body_name}_joint``.
        pos: body position in the world (m).
        quat: body orientation (w, x, y, z); normalized here.
        scale: uniform scale; mass scales by ``scale**3`` (see module docstring).
        rgba: colour; default: a fixed colour derived from the object name.
        visual: also add the visual mesh (if the model has one).
        contact: contact parameters of the collision geoms.

    Returns:
        The new body.

    Raises:
        InputError: duplicate body name, non-finite pose, zero quaternion or scale <= 0.
    """
    s = _check_scale(scale)
    pos = np.asarray(pos, float)
    quat = np.asarray(quat, float)
    if pos.shape != (3,) or quat.shape != (4,) or not (np.isfinite(pos).all()
                                                       and np.isfinite(quat).all()):
        raise InputError(f"object {body_name!r}: pos must be 3 and quat 4 finite numbers, got "
                         f"{pos.tolist()} and {quat.tolist()}")
    if np.linalg.norm(quat) < 1e-9:
        raise InputError(f"object {body_name!r}: quat (w, x, y, z) must be non-zero")
    if spec.body(body_name) is not None:
        raise InputError(f"object body name {body_name!r} is already used in the spec")
    colour = list(rgba) if rgba is not None else _colour(model.name)

    body = spec.worldbody.add_body(name=body_name, pos=pos.tolist(),
                                   quat=(quat / np.linalg.norm(quat)).tolist())
    body.add_freejoint(name=f"{body_name}_joint")
    body.explicitinertial = True
    body.mass = model.mass_at(s)
    body.ipos = (np.asarray(model.com) * s).tolist()
    body.fullinertia = (np.asarray(model.inertia) * s ** 5).tolist()

    mesh_scale = (np.asarray(model.mesh_scale) * s).tolist()
    for i, path in enumerate(model.collision_meshes):
        mesh = _mesh_asset(spec, path, mesh_scale, convex=True)
        body.add_geom(
            name=f"{body_name}_c{i:02d}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh,
            group=0, rgba=colour, friction=list(contact.friction), condim=contact.condim,
            solref=list(contact.solref), solimp=list(contact.solimp), margin=contact.margin)
    if visual and model.visual_mesh is not None:
        mesh = _mesh_asset(spec, model.visual_mesh, mesh_scale, convex=False)
        body.add_geom(name=f"{body_name}_visual", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=mesh, group=1, contype=0, conaffinity=0, mass=0.0, rgba=colour)
    return body


def _mesh_asset(spec: mujoco.MjSpec, path: Path, scale: list[float], convex: bool) -> str:
    """Name of the mesh asset for ``path`` at ``scale``, adding it on first use.

    The name holds a hash of the absolute path and the scale because MuJoCo scales per mesh
    asset, and two sets may hold files of the same name.
    """
    path = Path(path).resolve()
    key = hashlib.sha1(f"{path}|{scale}".encode()).hexdigest()[:10]
    name = f"obj_{path.stem}_{key}"
    if spec.mesh(name) is None:
        mesh = spec.add_mesh(name=name, file=str(path), scale=scale)
        # Mesh inertia is never used (the body inertia is explicit) but MuJoCo still computes
        # it; the hull/shell variants cannot fail on open or sliver meshes.
        mesh.inertia = (mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX if convex
                        else mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    return name


def _colour(name: str) -> list[float]:
    hue = int(hashlib.sha1(name.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    return [*colorsys.hsv_to_rgb(hue, 0.55, 0.85), 1.0]


def _check_scale(scale: float) -> float:
    s = float(scale)
    if not (np.isfinite(s) and s > 0):
        raise InputError(f"object scale must be a finite number > 0, got {scale!r}")
    return s
