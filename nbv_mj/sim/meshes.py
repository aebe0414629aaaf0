"""Mesh processing for object models: convexity, convex decomposition, mass properties and
byte-stable OBJ files (shared by the object generator and the VGN importer)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from nbv_mj.errors import InputError

# A part counts as convex when its volume fills this fraction of its hull (hull = what MuJoCo
# collides anyway, so a 3 % overfill costs less than a decomposition).
CONVEX_FILL = 0.97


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
