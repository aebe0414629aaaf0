"""The MuJoCo simulation: the world, the depth camera, object models and sets, scenes, targets
and ``SimRobot``, the robot interface on a simulated Panda.

The policies, the hardware driver, the robot interface and grasping never import it. The
public names resolve on first use, so that importing one module (say ``sim.object_sets``)
loads only what that module needs.
"""

from __future__ import annotations

from nbv_mj.lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "DepthCamera": "camera",
    "free_camera_hook": "camera",
    "generate_object_set": "object_generator",
    "GENERATED_SETS": "object_sets",
    "SHARED_SETS": "object_sets",
    "load_object_set": "object_sets",
    "set_names": "object_sets",
    "shared_objects_root": "object_sets",
    "ContactParams": "objects",
    "ObjectModel": "objects",
    "add_object": "objects",
    "SimRobot": "robot",
    "SCENE_KINDS": "scenes",
    "PlacedObject": "scenes",
    "Scene": "scenes",
    "SceneConfig": "scenes",
    "make_scene": "scenes",
    "ArmCollisionChecker": "simulation",
    "Simulation": "simulation",
    "TargetChoice": "targets",
    "select_target": "targets",
    "visible_pixels": "targets",
    "build_world": "world",
    "compile_world": "world",
    "free_hand_spec": "world",
    "world_spec": "world",
})
