"""Fast conservative collision checking: the arm as covering spheres against the exact tower primitives."""

from towerbench.collision.fast import FastChecker, SceneData, region_scene, scene_data
from towerbench.collision.spheres import ArmSpheres, arm_spheres, box_spheres, capsule_spheres, cylinder_spheres

__all__ = [
    "ArmSpheres",
    "FastChecker",
    "SceneData",
    "arm_spheres",
    "box_spheres",
    "capsule_spheres",
    "cylinder_spheres",
    "region_scene",
    "scene_data",
]
