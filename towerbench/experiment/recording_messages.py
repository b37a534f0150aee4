"""Foxglove message schemas and builders of the MCAP recording (:mod:`towerbench.experiment.recording`).

The schemas are hand-written jsonschema subsets of Foxglove's (``foxglove.SceneUpdate``,
``foxglove.FrameTransforms``), ROS's ``sensor_msgs/JointState`` (JSON with the ROS field names) and
towerbench's own ``towerbench/TrialSummary``; the builders return the JSON-ready dicts those schemas
describe. All positions are world-frame metres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: Frames: the world (tower) frame and the arm's base frame (MDH frame 0). Every robot link has the frame of
#: its URDF link name (``mount``, ``platform``, ``upper_gripper``, ``base_link``, ``link1`` … ``link6``,
#: ``tool``), so a URDF-based Foxglove scene and the recorded ``/robot`` primitives use the same frames.
WORLD_FRAME = "world"
BASE_FRAME = "base_link"
#: Joint names of ``/trial/joint_states`` when the trial meta has no ``joint_names``.
DEFAULT_JOINT_NAMES = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")

#: Topics (the schema of each: :data:`TOPIC_SCHEMAS`).
TOPIC_TOWER = "/tower"
TOPIC_ROBOT = "/robot"
TOPIC_TF = "/tf"
TOPIC_TREES = "/trial/trees"
TOPIC_PROBES = "/trial/bas_probes"
TOPIC_ELLIPSOID = "/trial/ellipsoid"
TOPIC_PATH = "/trial/path"
TOPIC_JOINTS = "/trial/joint_states"
TOPIC_SUMMARY = "/trial/summary"

#: ``LinePrimitive.type`` values used.
LINE_STRIP = 0
LINE_LIST = 2

# --------------------------------------------------------------------------- schemas (Foxglove subset)
_NUM = {"type": "number"}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
    "required": ["sec", "nsec"],
}
_VEC3 = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}, "required": ["x", "y", "z"]}
_QUAT = {
    "type": "object",
    "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM},
    "required": ["x", "y", "z", "w"],
}
_COLOR = {
    "type": "object",
    "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM},
    "required": ["r", "g", "b", "a"],
}
_POSE = {
    "type": "object",
    "properties": {"position": _VEC3, "orientation": _QUAT},
    "required": ["position", "orientation"],
}


def _obj(props: dict[str, Any], title: str) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props, "required": list(props)}


def _arr(item: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": item}


_CUBE = _obj({"pose": _POSE, "size": _VEC3, "color": _COLOR}, "foxglove.CubePrimitive")
_SPHERE = _obj({"pose": _POSE, "size": _VEC3, "color": _COLOR}, "foxglove.SpherePrimitive")
_CYLINDER = _obj(
    {"pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR},
    "foxglove.CylinderPrimitive",
)
_LINE = _obj(
    {
        "type": {"type": "integer", "enum": [0, 1, 2]},  # LINE_STRIP, LINE_LOOP, LINE_LIST
        "pose": _POSE,
        "thickness": _NUM,
        "scale_invariant": {"type": "boolean"},
        "points": _arr(_VEC3),
        "color": _COLOR,
        "colors": _arr(_COLOR),
        "indices": _arr({"type": "integer", "minimum": 0}),
    },
    "foxglove.LinePrimitive",
)
_KV = _obj({"key": {"type": "string"}, "value": {"type": "string"}}, "foxglove.KeyValuePair")
_ENTITY = _obj(
    {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _TIME,  # a duration; zero = forever
        "frame_locked": {"type": "boolean"},
        "metadata": _arr(_KV),
        "arrows": _arr({"type": "object"}),
        "cubes": _arr(_CUBE),
        "spheres": _arr(_SPHERE),
        "cylinders": _arr(_CYLINDER),
        "lines": _arr(_LINE),
        "triangles": _arr({"type": "object"}),
        "texts": _arr({"type": "object"}),
        "models": _arr({"type": "object"}),
    },
    "foxglove.SceneEntity",
)
_DELETION = _obj(
    {"timestamp": _TIME, "type": {"type": "integer", "enum": [0, 1]}, "id": {"type": "string"}},
    "foxglove.SceneEntityDeletion",
)

_FRAME_TRANSFORM = _obj(
    {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VEC3,
        "rotation": _QUAT,
    },
    "foxglove.FrameTransform",
)

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.SceneUpdate": _obj({"deletions": _arr(_DELETION), "entities": _arr(_ENTITY)}, "foxglove.SceneUpdate"),
    "foxglove.FrameTransforms": _obj({"transforms": _arr(_FRAME_TRANSFORM)}, "foxglove.FrameTransforms"),
    "sensor_msgs/JointState": _obj(
        {
            "header": _obj({"stamp": _TIME, "frame_id": {"type": "string"}}, "std_msgs/Header"),
            "name": _arr({"type": "string"}),
            "position": _arr(_NUM),
            "velocity": _arr(_NUM),
            "effort": _arr(_NUM),
        },
        "sensor_msgs/JointState",
    ),
    "towerbench/TrialSummary": {
        "title": "towerbench/TrialSummary",
        "type": "object",
        "properties": {
            "trial": {"type": "integer", "minimum": 0},
            "meta": {"type": "object"},
            "success": {"type": "boolean"},
            "status": {"type": "string"},
            "time_s": _NUM,
            "first_solution_time_s": {"type": ["number", "null"]},
            "iterations": {"type": "integer", "minimum": 0},
            "tree_sizes": _arr({"type": "integer"}),
            "cost": {"type": ["number", "null"]},
            "n_waypoints": {"type": "integer", "minimum": 0},
            "metrics": {"type": "object"},
            "playback_start": _TIME,  # log time at which the robot starts moving along the trajectory
            "playback_duration_s": _NUM,
            "trajectory_timing": {"type": ["string", "null"]},
        },
        "required": ["trial", "meta", "success", "status", "time_s", "iterations", "metrics"],
    },
}

TOPIC_SCHEMAS: dict[str, str] = {
    TOPIC_TOWER: "foxglove.SceneUpdate",
    TOPIC_ROBOT: "foxglove.SceneUpdate",
    TOPIC_TF: "foxglove.FrameTransforms",
    TOPIC_TREES: "foxglove.SceneUpdate",
    TOPIC_PROBES: "foxglove.SceneUpdate",
    TOPIC_ELLIPSOID: "foxglove.SceneUpdate",
    TOPIC_PATH: "foxglove.SceneUpdate",
    TOPIC_JOINTS: "sensor_msgs/JointState",
    TOPIC_SUMMARY: "towerbench/TrialSummary",
}


# --------------------------------------------------------------------------- message builders
def time_msg(ns: int) -> dict[str, int]:
    """A Foxglove ``Time`` (or duration) of ``ns`` nanoseconds."""
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def vec3(v: Sequence[float]) -> dict[str, float]:
    """A ``Vector3`` / ``Point3`` of the first three entries of ``v``."""
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat(q_xyzw: Sequence[float]) -> dict[str, float]:
    """A ``Quaternion`` of ``(x, y, z, w)``."""
    return {"x": float(q_xyzw[0]), "y": float(q_xyzw[1]), "z": float(q_xyzw[2]), "w": float(q_xyzw[3])}


def rgba(c: Sequence[float]) -> dict[str, float]:
    """A ``Color`` of ``(r, g, b, a)`` in [0, 1]."""
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


#: The pose of an entity whose points are already in the world frame.
IDENTITY_POSE = {"position": vec3((0, 0, 0)), "orientation": quat((0, 0, 0, 1))}


def pose(pos: Sequence[float], q_xyzw: Sequence[float] = (0, 0, 0, 1)) -> dict[str, Any]:
    """A ``Pose`` at ``pos`` with orientation ``q_xyzw``."""
    return {"position": vec3(pos), "orientation": quat(q_xyzw)}


def rotation_to_quat_xyzw(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a 3×3 rotation matrix (Shepperd's method, w ≥ 0)."""
    m = np.asarray(rot, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    out = np.asarray(q, float)
    out /= np.linalg.norm(out)
    return -out if out[3] < 0 else out


def scene_entity(
    eid: str, ns: int, frame_id: str = WORLD_FRAME, frame_locked: bool = False, **prims: list[dict[str, Any]]
) -> dict[str, Any]:
    """A ``SceneEntity`` that lives until replaced; ``prims`` by kind (``lines=[…]``).

    Args:
        eid: Entity id (an entity with the same id replaces it).
        ns: Timestamp (ns).
        frame_id: Frame of the primitives' poses.
        frame_locked: Follow the frame as its transform changes (robot links) instead of staying where the
            frame was at ``ns``.
    """
    ent: dict[str, Any] = {
        "timestamp": time_msg(ns),
        "frame_id": frame_id,
        "id": eid,
        "lifetime": time_msg(0),
        "frame_locked": frame_locked,
        "metadata": [],
    }
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        ent[key] = prims.get(key, [])
    return ent


def frame_transform(ns: int, parent: str, child: str, transform: np.ndarray) -> dict[str, Any]:
    """A ``FrameTransform`` from ``parent`` to ``child`` (``transform``: 4×4 pose of child in parent)."""
    t = np.asarray(transform, float)
    return {
        "timestamp": time_msg(ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vec3(t[:3, 3]),
        "rotation": quat(rotation_to_quat_xyzw(t[:3, :3])),
    }


def line_primitive(kind: int, points: np.ndarray, color: Sequence[float], thickness: float) -> dict[str, Any]:
    """A ``LinePrimitive`` (:data:`LINE_STRIP` or :data:`LINE_LIST`) through world ``points``, ``thickness`` px."""
    return {
        "type": kind,
        "pose": IDENTITY_POSE,
        "thickness": thickness,
        "scale_invariant": True,  # thickness in pixels: trees stay readable at any zoom
        "points": [vec3(p) for p in points],
        "color": rgba(color),
        "colors": [],
        "indices": [],
    }


def jsonable(v: Any) -> Any:
    """JSON-safe copy: numpy to Python, non-finite floats to None, unknown objects to str."""
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    if hasattr(v, "value") and isinstance(v.value, str):  # enums such as Status
        return v.value
    return str(v)
