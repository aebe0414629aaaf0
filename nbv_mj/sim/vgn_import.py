"""Import object folders in the VGN layout: ``NAME.urdf``, ``NAME_visual.obj``,
``NAME_collision.obj``.

The mass and an optional mesh ``scale`` come from the URDF. The collision mesh is split into
its connected components; components that are already convex are kept and concave ones are
decomposed with CoACD. The result (part files plus mass properties) is cached under
``cache_root()/<hash of the mesh bytes and scale>/``, so each mesh is processed once and later
loads only hash files. VGN's own packed and pile sets ship pre-decomposed convex parts, so
importing them never runs CoACD.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from nbv_mj.errors import InputError
from nbv_mj.sim.meshes import decompose, is_convex_enough, mass_summary, write_obj
from nbv_mj.sim.objects import ObjectModel

CACHE_ENV = "NBV_MJ_CACHE_DIR"
PROCESS_VERSION = 1  # bump when the part processing changes, to invalidate caches
BUILD_ATTEMPTS = 3  # builds of one cache entry before giving up (see _processed)
MIN_PART_VOLUME = 1e-9  # m^3 (1 mm^3): smaller components are slivers MuJoCo cannot hull


@dataclass(frozen=True)
class UrdfObject:
    """What an object URDF declares (the collision mesh's scale applies to the visual too)."""

    name: str
    mass: float
    collision: Path
    visual: Path | None
    scale: tuple[float, float, float]


def cache_root() -> Path:
    """Cache folder for processed collision meshes: ``$NBV_MJ_CACHE_DIR`` if set, else
    ``$XDG_CACHE_HOME/nbv_mj/objects`` (default ``~/.cache/nbv_mj/objects``)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(xdg) / "nbv_mj" / "objects"


def parse_urdf(path: Path) -> UrdfObject:
    """Read the mass and meshes of a single-link object URDF.

    Raises:
        InputError: unreadable XML, no or several links/collision meshes, missing or
            non-positive mass, bad scale, a collision origin other than identity, or a missing
            collision mesh file.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise InputError(f"URDF {path} is unreadable: {e}") from e
    links = root.findall("link")
    if root.tag != "robot" or len(links) != 1:
        raise InputError(f"URDF {path} must be a <robot> with exactly one <link> "
                         f"(found <{root.tag}> with {len(links)})")
    link = links[0]
    mass_el = link.find("inertial/mass")
    try:
        mass = float(mass_el.get("value"))  # type: ignore[union-attr, arg-type]
    except (AttributeError, TypeError, ValueError):
        raise InputError(f"URDF {path} needs <inertial><mass value=...> with a number") from None
    if not (np.isfinite(mass) and mass > 0):
        raise InputError(f"URDF {path}: mass must be > 0, got {mass}")
    meshes = link.findall("collision/geometry/mesh")
    if len(meshes) != 1:
        raise InputError(f"URDF {path} needs exactly one <collision><geometry><mesh> "
                         f"(found {len(meshes)}); primitive shapes are not supported")
    origin = link.find("collision/origin")
    if origin is not None and not _is_zero(origin.get("xyz", "0") + " " + origin.get("rpy", "0")):
        raise InputError(f"URDF {path}: a collision <origin> offset is not supported; bake it "
                         "into the mesh")
    collision = _mesh_file(path, meshes[0])
    if not collision.is_file():
        raise InputError(f"URDF {path}: collision mesh {collision} does not exist")
    visual_el = link.find("visual/geometry/mesh")
    visual = _mesh_file(path, visual_el) if visual_el is not None else None
    if visual is not None and not visual.is_file():
        visual = None  # rendering falls back to the collision parts
    return UrdfObject(path.stem, mass, collision, visual, _scale(path, meshes[0]))


def _is_zero(text: str) -> bool:
    try:
        return all(float(x) == 0 for x in text.split())
    except ValueError:
        return False


def _mesh_file(urdf: Path, mesh: ET.Element) -> Path:
    name = mesh.get("filename", "").removeprefix("file://")
    if not name:
        raise InputError(f"URDF {urdf}: <mesh> has no filename")
    return (urdf.parent / name).resolve()


def _scale(urdf: Path, mesh: ET.Element) -> tuple[float, float, float]:
    text = mesh.get("scale", "1 1 1").split()
    try:
        values = [float(x) for x in text]
    except ValueError:
        values = []
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or not all(np.isfinite(v) and v > 0 for v in values):
        raise InputError(f"URDF {urdf}: mesh scale must be 1 or 3 numbers > 0, got {text}")
    return tuple(values)  # type: ignore[return-value]


def load_vgn_object(urdf: Path, cache: Path | None = None) -> ObjectModel:
    """ObjectModel of one VGN-layout URDF, processing its collision mesh on first use.

    Args:
        urdf: the object's URDF.
        cache: cache folder (default ``cache_root()``).
    """
    info = parse_urdf(urdf)
    meta = _processed(info, cache or cache_root())
    return ObjectModel(
        name=info.name, visual_mesh=info.visual, collision_meshes=tuple(meta["paths"]),
        mass=info.mass, com=tuple(meta["com"]),
        inertia=tuple(info.mass * float(x) for x in meta["inertia_per_kg"]),
        aabb_min=tuple(meta["aabb_min"]), aabb_max=tuple(meta["aabb_max"]),
        radius_xy=meta["radius_xy"], category="vgn", mesh_scale=info.scale,
        source=str(Path(urdf).parent))


def load_vgn_folder(folder: Path, cache: Path | None = None) -> list[ObjectModel]:
    """Every ``*.urdf`` object of ``folder``, sorted by name; a broken one raises InputError."""
    return [load_vgn_object(p, cache) for p in sorted(Path(folder).glob("*.urdf"))]


def _processed(info: UrdfObject, cache: Path) -> dict:
    """Cached convex parts and mass properties (per kg) of ``info``'s collision mesh."""
    data = info.collision.read_bytes()
    key = hashlib.sha256(f"v{PROCESS_VERSION}|{info.scale}|".encode() + data).hexdigest()[:24]
    folder = cache / key
    meta = _read_meta(folder)
    # Several processes may build the same entry at once (datagen runs started together): one
    # that finds the entry gone again, swapped out by another, builds once more.
    for _ in range(BUILD_ATTEMPTS):
        if meta is not None:
            break
        _build(info, folder)
        meta = _read_meta(folder)
    if meta is None:
        raise InputError(f"object cache {folder} could not be written; check permissions "
                         f"or set {CACHE_ENV}")
    meta["paths"] = [folder / p for p in meta["parts"]]
    return meta


def _read_meta(folder: Path) -> dict | None:
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, ValueError):
        return None
    if meta.get("version") != PROCESS_VERSION or not all(
            (folder / p).is_file() for p in meta.get("parts", [])):
        return None
    return meta


def _build(info: UrdfObject, folder: Path) -> None:
    try:
        mesh = trimesh.load(info.collision, force="mesh", process=True)
    except Exception as e:  # trimesh raises many types for corrupt files
        raise InputError(f"collision mesh {info.collision} is unreadable: {e}") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"collision mesh {info.collision} has no triangles")
    to_scaled = np.diag([*info.scale, 1.0])
    # Parts stay in file units (add_object applies the scale); convexity is scale-invariant.
    parts = []
    for piece in mesh.split(only_watertight=False):
        if len(piece.vertices) < 4 or _hull_volume(piece.copy().apply_transform(to_scaled)) \
                < MIN_PART_VOLUME:
            continue
        parts += [piece] if is_convex_enough(piece) else decompose(piece)
    if not parts:
        raise InputError(f"collision mesh {info.collision} has no solid parts "
                         f"(all components smaller than {MIN_PART_VOLUME} m^3)")
    # Mass properties of the hulls, which is what MuJoCo collides.
    hulls = [p.copy().apply_transform(to_scaled).convex_hull for p in parts]
    summary = mass_summary(hulls, mass=1.0)

    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    names = [f"part_{i:02d}.obj" for i in range(len(parts))]
    for name, part in zip(names, parts):
        write_obj(tmp / name, part, decimals=6)
    meta = {"version": PROCESS_VERSION, "source": str(info.collision), "parts": names,
            "com": summary["com"], "inertia_per_kg": summary["inertia"],
            "aabb_min": summary["aabb_min"], "aabb_max": summary["aabb_max"],
            "radius_xy": summary["radius_xy"]}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
    if folder.exists() and _read_meta(folder) is None:
        # A stale or broken entry. Only one that exists now is removed: an entry that another
        # process renames into place after this check is left to the rename below, not deleted.
        shutil.rmtree(folder, ignore_errors=True)
    try:
        os.rename(tmp, folder)  # atomic: a concurrent loader sees all files or none
    except OSError:
        pass  # another process finished first; the caller re-reads its entry
    shutil.rmtree(tmp, ignore_errors=True)


def _hull_volume(mesh: trimesh.Trimesh) -> float:
    try:
        with np.errstate(invalid="ignore", divide="ignore"):  # flat pieces divide by 0
            return float(mesh.convex_hull.volume)
    except Exception:  # qhull fails on flat or degenerate pieces
        return 0.0
