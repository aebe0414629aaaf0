"""Procedural household-like objects: boxes, cylinders, bottles, cans, cups, mugs, bowls, blobs.

Every object is a closed triangle mesh standing upright in its own frame (base at z = 0, axis
on z) and sized for the Panda hand (8 cm stroke): its smallest horizontal extent is at most
7.4 cm, its height 4-20 cm, its mass 0.05-0.6 kg. Concave shapes are split into convex parts
with CoACD; shapes that nearly fill their hull keep the hull as their single collision part.

Object ``i`` of a split draws from its own generator seeded by ``(seed, split, i)``, so one
object regenerates alone, and adding objects never changes the others. Regenerate the
committed set with::

    python -m nbv_mj.sim.object_generator --out assets/objects --seed 0

(``generate_object_set``; the lead exposes it as ``nbv-mj objects``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from trimesh.creation import revolve

from nbv_mj.errors import InputError
from nbv_mj.sim.meshes import decompose, is_convex_enough, mass_summary, round_mesh, write_obj
from nbv_mj.sim.object_sets import MANIFEST_FORMAT, MANIFEST_NAME

GENERATOR_VERSION = 1
SPLITS = {"train": 0, "test": 1}
MAX_PARTS = 16
# Blobs are solid, so a few parts capture them; thin walls (cups, bowls) need the full budget.
PART_BUDGET = {"blob": 8}
MASS_RANGE = (0.05, 0.6)  # kg
SECTIONS = 32  # facets around revolved shapes
Profile = list[tuple[float, float]]  # (radius, height) polyline revolved about z


@dataclass
class GeneratedObject:
    """An object in memory, before it is written.

    Attributes:
        name: ``{split}_{index:02d}_{category}``.
        category: shape family.
        visual: the closed mesh (vertices rounded as written).
        parts: convex collision parts (empty until decomposed).
        density: kg/m^3 drawn for the category (mass = density * volume, clipped to
            ``MASS_RANGE``).
        dimensions: the shape parameters drawn (m), for the manifest.
    """

    name: str
    category: str
    visual: trimesh.Trimesh
    density: float
    dimensions: dict[str, float]
    parts: list[trimesh.Trimesh] = field(default_factory=list)

    @property
    def mass(self) -> float:
        return float(np.clip(self.density * self.visual.volume, *MASS_RANGE))


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _revolved(profile: Profile, sections: int = SECTIONS) -> trimesh.Trimesh:
    """Solid of revolution of ``profile``, which runs from the axis at the bottom outward and
    back to the axis at the top (so the result is closed and outward-facing)."""
    mesh = revolve(np.asarray(profile, float), sections=sections)
    mesh.merge_vertices()
    return mesh


def _arc(r0: float, r1: float, z0: float, z1: float, n: int) -> Profile:
    """Quarter-ellipse from (r0, z0), leaving horizontally, to (r1, z1), arriving vertically."""
    a = np.linspace(0.0, np.pi / 2, n)
    return [(r0 + (r1 - r0) * np.sin(t), z0 + (z1 - z0) * (1 - np.cos(t))) for t in a]


def _box(rng: np.random.Generator):
    w, d = sorted((_u(rng, 0.03, 0.07), _u(rng, 0.04, 0.11)))
    h = _u(rng, 0.04, 0.18)
    mesh = trimesh.creation.box((w, d, h))
    mesh.apply_translation((0, 0, h / 2))
    return mesh, _u(rng, 200, 600), {"width": w, "depth": d, "height": h}


def _cylinder(rng: np.random.Generator):
    r, h = _u(rng, 0.02, 0.036), _u(rng, 0.05, 0.18)
    mesh = _revolved([(0, 0), (r, 0), (r, h), (0, h)])
    return mesh, _u(rng, 300, 800), {"radius": r, "height": h}


def _can(rng: np.random.Generator):
    r, h, c = _u(rng, 0.026, 0.034), _u(rng, 0.06, 0.13), _u(rng, 0.003, 0.006)
    mesh = _revolved([(0, 0), (r - c, 0), (r, c), (r, h - c), (r - c, h), (0, h)])
    return mesh, _u(rng, 400, 900), {"radius": r, "height": h, "chamfer": c}


def _bottle(rng: np.random.Generator):
    r, h = _u(rng, 0.025, 0.036), _u(rng, 0.13, 0.2)
    neck = _u(rng, 0.011, 0.015)
    body_top, shoulder = h * _u(rng, 0.55, 0.7), h * _u(rng, 0.1, 0.15)
    cap_r, cap_h = neck + _u(rng, 0.001, 0.003), _u(rng, 0.012, 0.02)
    profile = [(0, 0), (r - 0.003, 0), (r, 0.003), (r, body_top)]
    # Shoulder: leaves the body vertically, meets the neck horizontally.
    profile += [(neck + (r - neck) * np.cos(t), body_top + shoulder * np.sin(t))
                for t in np.linspace(0, np.pi / 2, 6)[1:]]
    profile += [(neck, h - cap_h), (cap_r, h - cap_h), (cap_r, h), (0, h)]
    dims = {"radius": r, "height": h, "neck_radius": neck, "cap_radius": cap_r}
    return _revolved(profile), _u(rng, 300, 800), dims


def _cup_profile(r_bottom: float, r_top: float, h: float, wall: float,
                 base: float) -> Profile:
    inner_bottom = r_bottom - wall + (r_top - r_bottom) * base / h
    return [(0, 0), (r_bottom, 0), (r_top, h), (r_top - wall, h), (inner_bottom, base),
            (0, base)]


def _cup(rng: np.random.Generator):
    r_top, h = _u(rng, 0.03, 0.037), _u(rng, 0.06, 0.11)
    r_bottom = r_top * _u(rng, 0.75, 0.95)
    wall, base = _u(rng, 0.0035, 0.005), _u(rng, 0.004, 0.008)
    mesh = _revolved(_cup_profile(r_bottom, r_top, h, wall, base))
    dims = {"radius_top": r_top, "radius_bottom": r_bottom, "height": h, "wall": wall}
    return mesh, _u(rng, 1200, 2200), dims


def _tube(path: np.ndarray, radius: float, sides: int = 12) -> trimesh.Trimesh:
    """Closed tube of ``radius`` along ``path`` (k, 3) lying in the xz plane, capped at both
    ends."""
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    binormal = np.array([0.0, 1.0, 0.0])
    normal = np.cross(binormal, tangent)
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    rings = path[:, None] + radius * (np.cos(ang)[None, :, None] * normal[:, None]
                                      + np.sin(ang)[None, :, None] * binormal)
    k = len(path)
    idx = np.arange(k * sides).reshape(k, sides)
    nxt = np.roll(idx, -1, axis=1)
    faces = [np.stack([idx[:-1], nxt[:-1], nxt[1:]], -1).reshape(-1, 3),
             np.stack([idx[:-1], nxt[1:], idx[1:]], -1).reshape(-1, 3)]
    c0, c1 = k * sides, k * sides + 1
    faces.append(np.stack([np.full(sides, c0), nxt[0], idx[0]], -1))
    faces.append(np.stack([np.full(sides, c1), idx[-1], nxt[-1]], -1))
    verts = np.vstack([rings.reshape(-1, 3), path[0], path[-1]])
    mesh = trimesh.Trimesh(verts, np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _mug(rng: np.random.Generator):
    r, h = _u(rng, 0.03, 0.037), _u(rng, 0.07, 0.11)
    wall, base = _u(rng, 0.004, 0.006), _u(rng, 0.005, 0.008)
    body = _revolved(_cup_profile(r * _u(rng, 0.95, 1.0), r, h, wall, base))
    grip_r, reach = _u(rng, 0.004, 0.006), _u(rng, 0.018, 0.026)
    zc = h * _u(rng, 0.45, 0.55)
    half = min(zc, h - zc) - grip_r - 0.006
    half *= _u(rng, 0.8, 1.0)
    phi = np.linspace(-np.pi / 2, np.pi / 2, 13)
    # The handle's ends sit inside the wall, so cup and handle overlap into one solid.
    x0 = r - wall / 2
    path = np.stack([x0 + reach * np.cos(phi), np.zeros_like(phi), zc + half * np.sin(phi)], 1)
    handle = _tube(path, grip_r)
    dims = {"radius": r, "height": h, "wall": wall, "handle_reach": reach,
            "handle_radius": grip_r}
    # Two overlapping closed pieces, no boolean engine needed: their union is watertight for
    # rendering and mass, and each piece is decomposed on its own.
    return [body, handle], _u(rng, 1500, 2300), dims


def _bowl(rng: np.random.Generator):
    r, h = _u(rng, 0.03, 0.037), _u(rng, 0.04, 0.055)
    foot, wall = r * _u(rng, 0.45, 0.6), _u(rng, 0.004, 0.005)
    outer = _arc(foot, r, 0.0, h, 8)
    inner = _arc(foot - wall, r - wall, wall, h, 8)[::-1]
    mesh = _revolved([(0, 0), *outer, *inner, (0, wall)])
    return mesh, _u(rng, 1200, 2300), {"radius": r, "height": h, "wall": wall, "foot": foot}


def _blob(rng: np.random.Generator):
    sphere = trimesh.creation.icosphere(subdivisions=3)
    d = np.asarray(sphere.vertices)
    # Superquadric radius (p < 2 pointy, p > 2 boxy) times a few low-frequency ripples.
    p = _u(rng, 1.6, 3.5)
    radius = 1.0 / np.sum(np.abs(d) ** p, axis=1) ** (1 / p)
    for _ in range(5):
        k = rng.normal(size=3)
        k *= _u(rng, 2.0, 5.0) / np.linalg.norm(k)
        radius *= 1 + _u(rng, 0.03, 0.15) * np.sin(d @ k + _u(rng, 0, 2 * np.pi))
    verts = d * radius[:, None]
    target = np.array([_u(rng, 0.035, 0.07), _u(rng, 0.04, 0.09), _u(rng, 0.04, 0.1)])
    # Flatten the bottom so the blob stands where it is placed instead of rolling.
    lo = verts[:, 2].min()
    verts[:, 2] = np.maximum(verts[:, 2], lo + _u(rng, 0.12, 0.2) * np.ptp(verts[:, 2]))
    verts *= target / np.ptp(verts, axis=0)
    lo, hi = verts.min(0), verts.max(0)
    verts -= [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    mesh = trimesh.Trimesh(verts, sphere.faces, process=True)
    dims = {"extent_x": target[0], "extent_y": target[1], "height": target[2], "power": p}
    return mesh, _u(rng, 300, 800), dims


# Category -> shape function returning (mesh or closed pieces, density kg/m^3, dimensions).
CATEGORIES: dict[str, Callable] = {
    "box": _box, "cylinder": _cylinder, "bottle": _bottle, "can": _can,
    "cup": _cup, "mug": _mug, "bowl": _bowl, "blob": _blob,
}


def object_name(split: str, index: int) -> str:
    return f"{split}_{index:02d}_{category_of(index)}"


def category_of(index: int) -> str:
    """Categories cycle with the index, so every split is balanced."""
    names = list(CATEGORIES)
    return names[index % len(names)]


def generate_object(seed: int, split: str, index: int, decompose_parts: bool = True
                    ) -> GeneratedObject:
    """Object ``index`` of ``split`` for ``seed``, optionally with its convex parts.

    Raises:
        InputError: unknown split or negative index.
    """
    if split not in SPLITS:
        raise InputError(f"object split {split!r} is unknown; use one of {list(SPLITS)}")
    if index < 0:
        raise InputError(f"object index must be >= 0, got {index}")
    rng = np.random.default_rng([GENERATOR_VERSION, seed, SPLITS[split], index])
    category = category_of(index)
    shape, density, dims = CATEGORIES[category](rng)
    pieces = [round_mesh(p) for p in (shape if isinstance(shape, list) else [shape])]
    visual = pieces[0] if len(pieces) == 1 else round_mesh(trimesh.util.concatenate(pieces))
    obj = GeneratedObject(object_name(split, index), category, visual, density,
                          {k: round(float(v), 6) for k, v in dims.items()})
    if decompose_parts:
        # The mug's handle gets 4 parts of the 16, its body the rest.
        budgets = [MAX_PARTS - 4, 4] if len(pieces) == 2 else [PART_BUDGET.get(category,
                                                                                MAX_PARTS)]
        for piece, budget in zip(pieces, budgets):
            if is_convex_enough(piece):
                obj.parts.append(round_mesh(piece.convex_hull))
            else:
                obj.parts += [round_mesh(p) for p in decompose(piece, max_parts=budget)]
    return obj


def write_object(obj: GeneratedObject, folder: Path) -> dict:
    """Write ``obj``'s meshes into ``folder`` and return its manifest entry."""
    if not obj.parts:
        raise InputError(f"object {obj.name} has no collision parts; generate it with "
                         "decompose_parts=True")
    visual = f"{obj.name}_visual.obj"
    write_obj(folder / visual, obj.visual)
    parts = []
    for i, part in enumerate(obj.parts):
        parts.append(f"{obj.name}_collision_{i:02d}.obj")
        write_obj(folder / parts[-1], part)
    summary = mass_summary(obj.parts, obj.mass)
    return {
        "name": obj.name, "category": obj.category, "visual": visual, "collision": parts,
        "mass": round(obj.mass, 6), "dimensions": obj.dimensions,
        "extents": [round(float(x), 6) for x in obj.visual.extents],
        "com": _sig(summary["com"]), "inertia": _sig(summary["inertia"]),
        "aabb_min": _sig(summary["aabb_min"]), "aabb_max": _sig(summary["aabb_max"]),
        "radius_xy": _sig([summary["radius_xy"]])[0],
        "visual_faces": len(obj.visual.faces),
    }


def _sig(values, digits: int = 7) -> list[float]:
    return [float(f"{v:.{digits}g}") + 0.0 for v in values]


def generate_object_set(out_dir: str | Path, seed: int = 0, n_train: int = 40, n_test: int = 20,
                        log: Callable[[str], None] | None = print) -> dict[str, int]:
    """Generate the object set into ``out_dir/train`` and ``out_dir/test``.

    Each split folder gets ``NAME_visual.obj``, ``NAME_collision_XX.obj`` and one
    ``manifest.json``; stale ``.obj`` files and manifests there are removed first.

    Args:
        out_dir: destination (``assets/objects`` for the committed set).
        seed: master seed (the committed set uses 0).
        n_train, n_test: objects per split (categories cycle, so multiples of 8 balance them).
        log: progress callback (None for silence).

    Returns:
        Object count per split.
    """
    if n_train < 0 or n_test < 0:
        raise InputError(f"object counts must be >= 0, got n_train={n_train}, n_test={n_test}")
    counts = {}
    for split, n in (("train", n_train), ("test", n_test)):
        folder = Path(out_dir) / split
        folder.mkdir(parents=True, exist_ok=True)
        for stale in [*folder.glob("*.obj"), folder / MANIFEST_NAME]:
            stale.unlink(missing_ok=True)
        entries = []
        for i in range(n):
            t0 = time.perf_counter()
            obj = generate_object(seed, split, i)
            entries.append(write_object(obj, folder))
            if log:
                log(f"{obj.name}: {len(obj.parts)} parts, {obj.mass:.3f} kg, "
                    f"{time.perf_counter() - t0:.1f} s")
        manifest = {"format": MANIFEST_FORMAT, "generator_version": GENERATOR_VERSION,
                    "seed": seed, "split": split, "objects": entries}
        (folder / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        counts[split] = n
    return counts


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python -m nbv_mj.sim.object_generator --out DIR --seed S``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("assets/objects"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-train", type=int, default=40)
    parser.add_argument("--n-test", type=int, default=20)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    counts = generate_object_set(args.out, args.seed, args.n_train, args.n_test)
    print(f"wrote {counts} to {args.out} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
