"""MCAP recording of benchmark trials for Foxglove (JSON messages with hand-written jsonschema schemas).

Layout: one set of topics for the whole file; trial ``k`` (0-based, in ``trial()`` call order) occupies
the log-time slot ``[(k + 1) * TRIAL_PERIOD_NS, (k + 2) * TRIAL_PERIOD_NS)`` of a synthetic timeline, so
scrubbing Foxglove's timeline steps through the trials and the file does not depend on the wall clock.
Every scene entity keeps a fixed id across trials, so a trial's entities replace the previous trial's;
an entity a trial lacks (e.g. no ellipsoid) is deleted at that trial's start.

Topics (schema in parentheses):

* ``/tower`` (``foxglove.SceneUpdate``), at t = 0: cubes for boxes (members, plates), cylinders for
  bolts, in frame ``world``.
* ``/tf`` (``foxglove.FrameTransform``), at t = 0: ``world`` → ``base``, the robot base pose.
* ``/trial/trees`` (``foxglove.SceneUpdate``): one LINE_LIST (type 2) per tree, a segment parent→child
  per non-root node.
* ``/trial/bas_probes`` (``foxglove.SceneUpdate``): spheres at the BAS antenna probes.
* ``/trial/ellipsoid`` (``foxglove.SceneUpdate``): the informed-sampling ellipsoid as a sphere scaled by
  the radii and rotated (3-D, i.e. task space, only); ``c_best``/``c_min`` in the entity metadata.
* ``/trial/path`` (``foxglove.SceneUpdate``): LINE_STRIP (type 0) of the tool-tip path (green if
  successful, red otherwise).
* ``/trial/joint_states`` (``sensor_msgs/JointState``, JSON with the ROS field names): one message per
  path waypoint, spread over the first half of the trial's slot.
* ``/trial/summary`` (``towerbench/TrialSummary``): meta, status, timings, scalar metrics.

All positions are world-frame metres. Joint-space trees, probes and paths are drawn at their tool-tip
positions (through ``problem.ee_position``). Each :meth:`Recorder.trial` ends with ``Writer.flush()``, so
a killed run leaves a file whose flushed trials :func:`read_messages` recovers with the non-seeking reader.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, Writer

log = logging.getLogger(__name__)

#: Length of one trial's slot on the synthetic timeline (ns).
TRIAL_PERIOD_NS = 10_000_000_000
WORLD_FRAME = "world"
BASE_FRAME = "base"
DEFAULT_JOINT_NAMES = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")

TOPIC_TOWER = "/tower"
TOPIC_TF = "/tf"
TOPIC_TREES = "/trial/trees"
TOPIC_PROBES = "/trial/bas_probes"
TOPIC_ELLIPSOID = "/trial/ellipsoid"
TOPIC_PATH = "/trial/path"
TOPIC_JOINTS = "/trial/joint_states"
TOPIC_SUMMARY = "/trial/summary"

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

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.SceneUpdate": _obj(
        {"deletions": _arr(_DELETION), "entities": _arr(_ENTITY)}, "foxglove.SceneUpdate"
    ),
    "foxglove.FrameTransform": _obj(
        {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VEC3,
            "rotation": _QUAT,
        },
        "foxglove.FrameTransform",
    ),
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
        },
        "required": ["trial", "meta", "success", "status", "time_s", "iterations", "metrics"],
    },
}

TOPIC_SCHEMAS: dict[str, str] = {
    TOPIC_TOWER: "foxglove.SceneUpdate",
    TOPIC_TF: "foxglove.FrameTransform",
    TOPIC_TREES: "foxglove.SceneUpdate",
    TOPIC_PROBES: "foxglove.SceneUpdate",
    TOPIC_ELLIPSOID: "foxglove.SceneUpdate",
    TOPIC_PATH: "foxglove.SceneUpdate",
    TOPIC_JOINTS: "sensor_msgs/JointState",
    TOPIC_SUMMARY: "towerbench/TrialSummary",
}

# --------------------------------------------------------------------------- message helpers
_TREE_COLORS = ((0.15, 0.45, 0.95, 0.6), (0.95, 0.45, 0.15, 0.6), (0.3, 0.75, 0.3, 0.6))
_FASTENER = (0.25, 0.25, 0.28, 1.0)
_KIND_COLORS = {
    "bolt": _FASTENER,
    "bolt_head": _FASTENER,
    "bolt_shank": _FASTENER,
    "nut": _FASTENER,
    "plate": (0.55, 0.55, 0.6, 1.0),
}
#: Bulky record fields left out of the summary's ``meta`` (they are on their own topics).
_BULKY = ("joint_path", "ee_path")
_MEMBER_COLOR = (0.72, 0.74, 0.78, 1.0)


def _time(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _vec(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat(q_xyzw: Sequence[float]) -> dict[str, float]:
    return {"x": float(q_xyzw[0]), "y": float(q_xyzw[1]), "z": float(q_xyzw[2]), "w": float(q_xyzw[3])}


def _color(c: Sequence[float]) -> dict[str, float]:
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


_IDENTITY = {"position": _vec((0, 0, 0)), "orientation": _quat((0, 0, 0, 1))}


def _pose(pos: Sequence[float], q_xyzw: Sequence[float] = (0, 0, 0, 1)) -> dict[str, Any]:
    return {"position": _vec(pos), "orientation": _quat(q_xyzw)}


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


def _entity(eid: str, ns: int, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    ent: dict[str, Any] = {
        "timestamp": _time(ns),
        "frame_id": WORLD_FRAME,
        "id": eid,
        "lifetime": _time(0),
        "frame_locked": False,
        "metadata": [],
    }
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        ent[key] = prims.get(key, [])
    return ent


def _line(kind: int, points: np.ndarray, color: Sequence[float], thickness: float) -> dict[str, Any]:
    return {
        "type": kind,
        "pose": _IDENTITY,
        "thickness": thickness,
        "scale_invariant": True,  # thickness in pixels: trees stay readable at any zoom
        "points": [_vec(p) for p in points],
        "color": _color(color),
        "colors": [],
        "indices": [],
    }


def _jsonable(v: Any) -> Any:
    """JSON-safe copy: numpy to Python, non-finite floats to None, unknown objects to str."""
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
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


# --------------------------------------------------------------------------- recorder
class Recorder:
    """Writes a tower scene and any number of trials to one MCAP file.

    Use as a context manager or call :meth:`close` in ``finally`` (the MCAP writer has no context
    manager of its own and only a finished file carries the summary/index).

    Args:
        path: Output ``.mcap`` file (parent directories are created).
        compression: MCAP chunk compression (``"zstd"``, ``"lz4"`` or ``"none"``).
    """

    def __init__(self, path: str | Path, compression: str = "zstd") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"unknown compression {compression!r}; choose one of {sorted(comp)}")
        self._stream: IO[bytes] = open(self.path, "wb")  # closed in close()
        self._writer = Writer(self._stream, compression=comp[compression])
        self._writer.start(profile="", library="towerbench")
        self._channels: dict[str, int] = {}
        schema_ids = {
            name: self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(s).encode())
            for name, s in SCHEMAS.items()
        }
        for topic, schema in TOPIC_SCHEMAS.items():
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[schema]
            )
        self._seq = 0
        self.n_trials = 0
        self._closed = False

    # -------------------------------------------------------------- low level
    def _write(self, topic: str, ns: int, msg: Mapping[str, Any]) -> None:
        if self._closed:
            raise RuntimeError(f"recorder {self.path} is closed")
        data = json.dumps(_jsonable(msg), separators=(",", ":"), allow_nan=False).encode()
        self._writer.add_message(
            self._channels[topic], log_time=ns, data=data, publish_time=ns, sequence=self._seq
        )
        self._seq += 1

    def flush(self) -> None:
        """Write the chunk in progress and flush the file (a crash after this loses nothing before it)."""
        self._writer.flush()

    # -------------------------------------------------------------- scene
    def scene(self, world_or_primitives: Any, base_pose: np.ndarray | None = None) -> None:
        """Write the static tower (``/tower``) and the robot base transform (``/tf``) at t = 0.

        Args:
            world_or_primitives: A ``World`` (its ``primitives`` and ``base_pose`` are used) or an
                iterable of primitives with ``name``, ``kind``, ``center``, ``quat_xyzw`` and either
                ``half_extents`` (box) or ``radius`` + ``length`` (cylinder, axis = local z).
            base_pose: 4×4 world pose of the robot base; defaults to the world's ``base_pose``.
        """
        prims = getattr(world_or_primitives, "primitives", world_or_primitives)
        if base_pose is None:
            base_pose = getattr(world_or_primitives, "base_pose", None)
        cubes: list[dict[str, Any]] = []
        cylinders: list[dict[str, Any]] = []
        for p in prims:
            kind = str(getattr(p, "kind", ""))
            color = _color(_KIND_COLORS.get(kind, _MEMBER_COLOR))
            pose = _pose(p.center, getattr(p, "quat_xyzw", (0, 0, 0, 1)))
            if getattr(p, "half_extents", None) is not None:
                cubes.append(
                    {"pose": pose, "size": _vec(2.0 * np.asarray(p.half_extents, float)), "color": color}
                )
            elif getattr(p, "radius", None) is not None:
                d = 2.0 * float(p.radius)
                size = {"x": d, "y": d, "z": float(p.length)}
                cylinders.append(
                    {"pose": pose, "size": size, "bottom_scale": 1.0, "top_scale": 1.0, "color": color}
                )
            else:
                log.warning(
                    "primitive %s of kind %r has neither half_extents nor radius; skipped",
                    getattr(p, "name", "?"),
                    kind,
                )
        ent = _entity("tower", 0, cubes=cubes, cylinders=cylinders)
        ent["metadata"] = [
            {"key": "boxes", "value": str(len(cubes))},
            {"key": "cylinders", "value": str(len(cylinders))},
        ]
        self._write(TOPIC_TOWER, 0, {"deletions": [], "entities": [ent]})
        if base_pose is not None:
            t = np.asarray(base_pose, float)
            self._write(
                TOPIC_TF,
                0,
                {
                    "timestamp": _time(0),
                    "parent_frame_id": WORLD_FRAME,
                    "child_frame_id": BASE_FRAME,
                    "translation": _vec(t[:3, 3]),
                    "rotation": _quat(rotation_to_quat_xyzw(t[:3, :3])),
                },
            )
        self.flush()

    # -------------------------------------------------------------- trials
    def trial(
        self,
        meta: Mapping[str, Any],
        problem: Any,
        result: Any,
        metrics: Mapping[str, Any] | None = None,
    ) -> int:
        """Write one trial's messages in its time slot and flush.

        Args:
            meta: Identifies the trial (planner, region, query, run, seed, space, …; the runner passes its
                results record); stored in the summary without ``joint_path``/``ee_path``.
            problem: The ``PlanningProblem`` (``dim``, ``ee_position``, ``to_joints_batch``); may be None
                when every point is already a 3-D world position and ``metrics`` has ``joint_path``.
            result: A ``PlanResult``; ``extra`` may hold ``trees`` [(nodes, parents), …], ``bas_probes``
                (points) and ``ellipsoid`` {center, rotation, radii, c_best, c_min}.
            metrics: A ``PathMetrics`` or its ``to_dict()`` (``ee_path`` and ``joint_path`` are drawn when
                present; other fields go to the summary).

        Returns:
            The trial's index ``k`` (its slot on the timeline).
        """
        k = self.n_trials
        t0 = (k + 1) * TRIAL_PERIOD_NS
        if metrics is not None and hasattr(metrics, "to_dict"):  # a PathMetrics
            metrics = metrics.to_dict()
        metrics = dict(metrics or {})
        extra = getattr(result, "extra", None) or {}

        lines = []
        for i, tree in enumerate(extra.get("trees") or []):
            nodes, parents = np.asarray(tree[0], float), np.asarray(tree[1], int).reshape(-1)
            if len(nodes) == 0:
                continue
            pts = _to_world(problem, nodes)
            child = np.flatnonzero(parents >= 0)
            seg = np.empty((2 * len(child), 3))
            seg[0::2] = pts[parents[child]]
            seg[1::2] = pts[child]
            lines.append(_line(LINE_LIST, seg, _TREE_COLORS[i % len(_TREE_COLORS)], 1.0))
        if lines:
            self._scene_topic(TOPIC_TREES, "trees", t0, lines=lines)
        else:
            self._delete(TOPIC_TREES, "trees", t0)

        probes = extra.get("bas_probes")
        if probes is not None and len(probes):
            pts = _to_world(problem, np.asarray(probes, float))
            size = _vec((0.008, 0.008, 0.008))
            spheres = [{"pose": _pose(p), "size": size, "color": _color((0.9, 0.1, 0.6, 0.8))} for p in pts]
            self._scene_topic(TOPIC_PROBES, "bas_probes", t0, spheres=spheres)
        else:
            self._delete(TOPIC_PROBES, "bas_probes", t0)

        ell = extra.get("ellipsoid")
        sphere = _ellipsoid_sphere(ell) if ell else None
        if sphere is not None:
            ent = _entity("ellipsoid", t0, spheres=[sphere])
            ent["metadata"] = [
                {"key": k_, "value": repr(float(ell[k_]))}
                for k_ in ("c_best", "c_min")
                if ell.get(k_) is not None
            ]
            self._write(TOPIC_ELLIPSOID, t0, {"deletions": [], "entities": [ent]})
        else:
            self._delete(TOPIC_ELLIPSOID, "ellipsoid", t0)

        path = getattr(result, "path", None)
        ee = metrics.get("ee_path")
        if ee is None and path is not None and len(path):
            ee = _to_world(problem, np.asarray(path, float))
        if ee is not None and len(ee) >= 2:
            color = (0.1, 0.8, 0.2, 1.0) if getattr(result, "success", False) else (0.9, 0.2, 0.2, 1.0)
            self._scene_topic(
                TOPIC_PATH, "path", t0, lines=[_line(LINE_STRIP, np.asarray(ee, float), color, 4.0)]
            )
        else:
            self._delete(TOPIC_PATH, "path", t0)

        joints = metrics.get("joint_path")
        if joints is None and path is not None and len(path) and problem is not None:
            joints = np.asarray(problem.to_joints_batch(np.asarray(path, float)))
        joints = [] if joints is None else np.asarray(joints, float)
        names = list(meta.get("joint_names", DEFAULT_JOINT_NAMES))
        step = (TRIAL_PERIOD_NS // 2) // max(1, len(joints))
        for i, q in enumerate(joints):
            ns = t0 + i * step
            msg = {
                "header": {"stamp": _time(ns), "frame_id": BASE_FRAME},
                "name": names[: len(q)],
                "position": q,
                "velocity": [],
                "effort": [],
            }
            self._write(TOPIC_JOINTS, ns, msg)

        summary = {
            "trial": k,
            "meta": {m: v for m, v in meta.items() if m not in _BULKY},
            "success": bool(getattr(result, "success", False)),
            "status": getattr(result, "status", "unknown"),
            "time_s": float(getattr(result, "time_s", 0.0)),
            "first_solution_time_s": getattr(result, "first_solution_time_s", None),
            "iterations": int(getattr(result, "iterations", 0)),
            "tree_sizes": list(getattr(result, "tree_sizes", []) or []),
            "cost": getattr(result, "cost", None),
            "n_waypoints": len(joints),
            "metrics": {m: v for m, v in metrics.items() if m not in ("ee_path", "joint_path")},
        }
        self._write(TOPIC_SUMMARY, t0, summary)
        self.n_trials += 1
        self.flush()
        return k

    def _scene_topic(self, topic: str, eid: str, ns: int, **prims: list[dict[str, Any]]) -> None:
        self._write(topic, ns, {"deletions": [], "entities": [_entity(eid, ns, **prims)]})

    def _delete(self, topic: str, eid: str, ns: int) -> None:
        # remove the previous trial's entity so stale diagnostics are not shown with this trial
        self._write(
            topic, ns, {"deletions": [{"timestamp": _time(ns), "type": 0, "id": eid}], "entities": []}
        )

    # -------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Finish the MCAP file (summary, index, footer) and close it; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _to_world(problem: Any, xs: np.ndarray) -> np.ndarray:
    """World tool-tip positions of planning-space points (3-D points pass through)."""
    xs = np.atleast_2d(np.asarray(xs, float))
    if xs.shape[1] == 3 and (problem is None or getattr(problem, "space", "task") == "task"):
        return xs
    if problem is None:
        raise ValueError(f"{xs.shape[1]}-D points need a problem to map them to world positions")
    try:  # World.ee_position is batched; one FK call for the whole tree
        out = np.asarray(problem.ee_position(xs), float)
        if out.shape == (len(xs), 3):
            return out
    except (ValueError, TypeError, IndexError):
        pass
    return np.stack([np.asarray(problem.ee_position(x), float).reshape(3) for x in xs])


def _ellipsoid_sphere(ell: Mapping[str, Any]) -> dict[str, Any] | None:
    """A SpherePrimitive scaled and rotated to the informed ellipsoid (None unless 3-D and finite)."""
    center = np.asarray(ell.get("center", []), float).reshape(-1)
    radii = np.asarray(ell.get("radii", []), float).reshape(-1)
    if (
        center.shape != (3,)
        or radii.shape != (3,)
        or not (np.isfinite(center).all() and np.isfinite(radii).all())
    ):
        return None
    rot = np.asarray(ell.get("rotation", np.eye(3)), float)
    if np.linalg.det(rot) < 0:  # an SVD-built frame can be a reflection; the shape is symmetric
        rot = rot.copy()
        rot[:, 2] *= -1
    return {
        "pose": _pose(center, rotation_to_quat_xyzw(rot)),
        "size": _vec(2.0 * radii),
        "color": _color((0.95, 0.8, 0.1, 0.15)),
    }


# --------------------------------------------------------------------------- reading back
def read_messages(path: str | Path, recover: bool = False) -> Iterator[tuple[str, str, int, dict[str, Any]]]:
    """Decoded messages of a recording as ``(topic, schema name, log_time_ns, payload)``.

    Args:
        path: The ``.mcap`` file.
        recover: Read a file whose writer never finished (a crashed run) with the non-seeking reader and
            stop quietly at the truncated end; every flushed trial is returned.
    """
    with open(path, "rb") as f:
        if not recover:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                yield channel.topic, schema.name if schema else "", message.log_time, json.loads(message.data)
            return
        # file order (log_time_order=True would buffer everything and lose it all at the torn end)
        iterator = NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)
        got: list[tuple[str, str, int, dict[str, Any]]] = []
        while True:
            try:
                schema, channel, message = next(iterator)
            except StopIteration:
                break
            except Exception as err:  # any error past the last flushed chunk ends recovery
                log.info("recovery of %s stopped at the truncated end: %s", path, err)
                break
            name = schema.name if schema else ""
            got.append((channel.topic, name, message.log_time, json.loads(message.data)))
    yield from sorted(got, key=lambda m: m[2])  # log-time order like the seeking path; ties in file order
