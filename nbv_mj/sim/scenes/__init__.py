"""Scenes: the plain-data model, the seeded generators, YAML scene files and the one entry point.

- ``model``: :class:`Scene` and :class:`PlacedObject` and their JSON form;
- ``generate``: VGN's ``packed`` and ``pile`` generators, the authors' reference scene, settling;
- ``yaml_file``: explicit scenes from a YAML file (``assets/scenes``);
- ``make``: :func:`make_scene`, which picks one of the above by name or file;
- ``snapshot``: a scene's initial view and target, saved as files.

The public names resolve on first use: ``simulation`` imports ``model``, which must not pull in
the generators (they import ``simulation``).
"""

from __future__ import annotations

from nbv_mj.lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "ReferenceSceneConfig": "generate",
    "SceneConfig": "generate",
    "generate_packed": "generate",
    "generate_pile": "generate",
    "generate_reference": "generate",
    "perturbed_home": "generate",
    "place_packed": "generate",
    "settle_scene": "generate",
    "SCENE_KINDS": "make",
    "make_scene": "make",
    "PlacedObject": "model",
    "Scene": "model",
    "save_depth_png": "snapshot",
    "save_segmentation_png": "snapshot",
    "snapshot_scene": "snapshot",
    "load_scene_yaml": "yaml_file",
    "rpy_to_quat": "yaml_file",
})
