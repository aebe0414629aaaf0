"""One entry point for every scene source: ``packed``, ``pile`` or a YAML file."""

from __future__ import annotations

from pathlib import Path

from nbv_mj.errors import InputError
from nbv_mj.sim.generators import SceneConfig, generate_packed, generate_pile
from nbv_mj.sim.objects import ObjectModel, load_object_set
from nbv_mj.sim.scene import Scene
from nbv_mj.sim.scene_yaml import load_scene_yaml

SCENE_KINDS = ("packed", "pile")


def make_scene(kind_or_file: str, seed: int, objects: str | None = None,
               config: SceneConfig = SceneConfig()) -> tuple[Scene, dict[str, ObjectModel]]:
    """Generate (or load) a scene and return it with the object models it uses, by name."""
    if kind_or_file in SCENE_KINDS:
        set_name = objects or "test"
        models = load_object_set(set_name)
        generate = generate_packed if kind_or_file == "packed" else generate_pile
        scene = generate(models, seed, str(set_name), config)
    elif kind_or_file.endswith((".yaml", ".yml")):
        scene = load_scene_yaml(kind_or_file, seed)
        set_name = objects or scene.object_set
        models = load_object_set(set_name)
        known = {m.name for m in models}
        missing = sorted({o.model for o in scene.objects} - known)
        if missing:
            raise InputError(f"scene file {kind_or_file} uses objects {missing} that are not in the "
                             f"object set {set_name!r}; pick another --objects set or fix the names")
    else:
        hint = " (file not found)" if not Path(kind_or_file).exists() else ""
        raise InputError(f"unknown scene {kind_or_file!r}{hint}; use one of {list(SCENE_KINDS)} or a .yaml file")
    return scene, {m.name: m for m in models}
