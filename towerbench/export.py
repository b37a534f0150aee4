"""Export a region as files any tool can load: tower URDF, robot URDF and ``scene.json``.

``scene.json`` (format ``towerbench-scene/1``) holds everything needed to rebuild exactly the scene the
planners see; all values SI (metres, radians), poses as 4×4 row-major matrices in the world frame:

* ``region``: id, name, description;
* ``tower_urdf`` / ``robot_urdf``: file names next to ``scene.json``;
* ``robot_mount_pose``: pose at which to load the robot URDF root (``mount`` link);
* ``robot_base_pose``: pose of the arm base (MDH frame 0, link ``base_link``);
* ``climb``: the climbing-joint value baked into the robot URDF as a fixed joint;
* ``joint_names``: arm joints in planning order; ``joint_lower`` / ``joint_upper``;
* ``collision_margin`` (arm–tower), ``self_collision_margin``, ``self_collision_pairs``, ``max_sweep``
  (largest arm-point step between checked configurations);
* ``tool``: tool length along the flange z axis; the end effector is the tool tip;
* ``queries``: the query set (format of :mod:`towerbench.queries.model`).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import __version__
from towerbench import robot as rb
from towerbench.problem import DEFAULT_MAX_SWEEP
from towerbench.queries.model import Query, load_queries
from towerbench.world import World

SCENE_FORMAT = "towerbench-scene/1"


def scene_dict(world: World, queries: list[Query]) -> dict[str, Any]:
    """The ``scene.json`` content for a world and its queries."""
    r = world.region
    return {
        "format": SCENE_FORMAT,
        "towerbench_version": __version__,
        "region": {"id": r.id, "name": r.name, "description": r.description},
        "tower_urdf": "tower.urdf",
        "robot_urdf": "robot.urdf",
        "robot_mount_pose": np.asarray(world.mount_pose).tolist(),
        "robot_base_pose": np.asarray(world.base_pose).tolist(),
        "climb": world.climb,
        "joint_names": list(rb.JOINT_NAMES),
        "joint_lower": np.asarray(rb.JOINT_LOWER).tolist(),
        "joint_upper": np.asarray(rb.JOINT_UPPER).tolist(),
        "collision_margin": world.margin,
        "self_collision_margin": world.self_margin,
        "self_collision_pairs": [list(p) for p in rb.SELF_COLLISION_PAIRS],
        "max_sweep": DEFAULT_MAX_SWEEP,
        "tool": {"length": float(rb.TOOL_LENGTH), "tcp_link": "tool"},
        "queries": {"format": "towerbench-queries/1", "region": r.id, "queries": [q.to_dict() for q in queries]},
    }


def export_region(region: int | str, out: str | Path, margin: float = 0.005, climb: float | None = None) -> Path:
    """Write ``tower.urdf``, ``robot.urdf`` and ``scene.json`` of ``region`` into ``out``.

    Returns:
        The path of ``scene.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with World(region, margin=margin, climb=climb) as world:
        shutil.copyfile(world.spec.tower_urdf, out / "tower.urdf")
        shutil.copyfile(world.spec.robot_urdf, out / "robot.urdf")
        queries = load_queries(world.region.id)
        doc = scene_dict(world, queries)
    path = out / "scene.json"
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return path


def load_scene(path: str | Path) -> tuple[World, list[Query]]:
    """Rebuild a :class:`World` from an exported ``scene.json`` (loads the exported URDFs)."""
    from towerbench.queries.model import parse_query_set

    path = Path(path)
    doc = json.loads(path.read_text())
    world = World(
        doc["region"]["id"],
        margin=doc["collision_margin"],
        self_margin=doc["self_collision_margin"],
        climb=doc["climb"],
        tower_urdf=path.parent / doc["tower_urdf"],
        robot_urdf=path.parent / doc["robot_urdf"],
        mount_pose=np.asarray(doc["robot_mount_pose"], float),
    )
    return world, parse_query_set(doc["queries"], str(path))
