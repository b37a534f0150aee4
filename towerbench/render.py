"""Offscreen pictures of a region (PyBullet TinyRenderer: works in DIRECT mode without a display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet

from towerbench.queries.model import get_query
from towerbench.types import FloatArray
from towerbench.world import World


def camera_image(
    world: World,
    target: FloatArray,
    distance: float = 2.2,
    yaw: float = 200.0,
    pitch: float = -20.0,
    width: int = 640,
    height: int = 480,
) -> np.ndarray:
    """An RGB image (H, W, 3) uint8 of the world from an orbit camera around ``target``."""
    c = world.client
    view = c.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=[float(v) for v in target],
        distance=distance,
        yaw=yaw,
        pitch=pitch,
        roll=0,
        upAxisIndex=2,
    )
    proj = c.computeProjectionMatrixFOV(fov=50, aspect=width / height, nearVal=0.05, farVal=20.0)
    _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]


def add_marker(
    world: World, position: FloatArray, rgba: tuple[float, float, float, float], radius: float = 0.02
) -> int:
    """A visual-only sphere (no collision) at ``position``; returns its body id."""
    c = world.client
    vis = c.createVisualShape(pybullet.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba))
    return c.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[float(v) for v in position])


def render_region(region: int | str, query: int, out: str | Path, width: int = 640, height: int = 480) -> Path:
    """Write a PNG of ``region`` with the robot at query ``query``'s start (left) and goal (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    with World(region) as world:
        q = get_query(world.region.id, query)
        add_marker(world, q.start_position, (0.1, 0.8, 0.1, 1.0))
        add_marker(world, q.goal_position, (0.9, 0.1, 0.1, 1.0))
        target = (q.start_position + q.goal_position) / 2
        images = []
        for joints in (q.start_joints, q.goal_joints):
            world.set_joints(joints)
            images.append(camera_image(world, target, width=width, height=height))
        fig, axes = plt.subplots(1, 2, figsize=(2 * width / 100, height / 100 + 0.5), dpi=100)
        for ax, img, title in zip(axes, images, ("start", "goal"), strict=False):
            ax.imshow(img)
            ax.set_title(f"region {world.region.id} ({world.region.name}) – query {query} {title}")
            ax.axis("off")
        fig.tight_layout()
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out)
        plt.close(fig)
    return out
