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
A trial's messages are built first and written together, so an interruption while a trial is being
recorded (SIGTERM turned into an exception) leaves no half trial, and :meth:`Recorder.close` in a
``finally:`` still finishes a valid file.

A recorder never overwrites a recording: a resumed run records into a new file per attempt
(:func:`attempt_path`: ``trials.mcap``, ``trials.1.mcap``, …), and :func:`recording_files` lists them in
attempt order. Message schemas and builders live in :mod:`towerbench.bench.recording_messages`.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, Writer

from towerbench.bench.recording_messages import (
    BASE_FRAME,
    DEFAULT_JOINT_NAMES,
    LINE_LIST,
    LINE_STRIP,
    SCHEMAS,
    TOPIC_ELLIPSOID,
    TOPIC_JOINTS,
    TOPIC_PATH,
    TOPIC_PROBES,
    TOPIC_SCHEMAS,
    TOPIC_SUMMARY,
    TOPIC_TF,
    TOPIC_TOWER,
    TOPIC_TREES,
    WORLD_FRAME,
    jsonable,
    line_primitive,
    pose,
    quat,
    rgba,
    rotation_to_quat_xyzw,
    scene_entity,
    time_msg,
    vec3,
)

log = logging.getLogger(__name__)

#: Length of one trial's slot on the synthetic timeline (ns).
TRIAL_PERIOD_NS = 10_000_000_000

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


# --------------------------------------------------------------------------- recorder
class Recorder:
    """Writes a tower scene and any number of trials to one new MCAP file.

    Use as a context manager or call :meth:`close` in ``finally`` (the MCAP writer has no context
    manager of its own and only a finished file carries the summary/index).

    Args:
        path: Output ``.mcap`` file (parent directories are created). It must not exist unless
            ``overwrite`` is set: a resumed run records into :func:`attempt_path` instead.
        compression: MCAP chunk compression (``"zstd"``, ``"lz4"`` or ``"none"``).
        overwrite: Replace an existing file at ``path``.

    Raises:
        ValueError: Unknown compression.
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """

    def __init__(self, path: str | Path, compression: str = "zstd", *, overwrite: bool = False) -> None:
        self.path = Path(path)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"unknown compression {compression!r}; choose one of {sorted(comp)}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:  # "x": never truncate a recording of finished trials
            self._stream: IO[bytes] = open(self.path, "wb" if overwrite else "xb")  # closed in close()
        except FileExistsError as err:
            raise FileExistsError(f"recording {str(self.path)!r} exists; record into a new file") from err
        self._closed = False
        self._seq = 0
        self.n_trials = 0
        try:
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
        except BaseException:
            self._closed = True
            self._stream.close()
            raise

    # -------------------------------------------------------------- low level
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder {self.path} is closed")

    def flush(self) -> None:
        """Write the chunk in progress and flush the file (a crash after this loses nothing before it)."""
        self._check_open()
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
            color = rgba(_KIND_COLORS.get(kind, _MEMBER_COLOR))
            prim_pose = pose(p.center, getattr(p, "quat_xyzw", (0, 0, 0, 1)))
            if getattr(p, "half_extents", None) is not None:
                cubes.append({"pose": prim_pose, "size": vec3(2.0 * np.asarray(p.half_extents, float)), "color": color})
            elif getattr(p, "radius", None) is not None:
                d = 2.0 * float(p.radius)
                size = {"x": d, "y": d, "z": float(p.length)}
                cylinders.append(
                    {"pose": prim_pose, "size": size, "bottom_scale": 1.0, "top_scale": 1.0, "color": color}
                )
            else:
                log.warning(
                    "primitive %s of kind %r has neither half_extents nor radius; skipped",
                    getattr(p, "name", "?"),
                    kind,
                )
        ent = scene_entity("tower", 0, cubes=cubes, cylinders=cylinders)
        ent["metadata"] = [
            {"key": "boxes", "value": str(len(cubes))},
            {"key": "cylinders", "value": str(len(cylinders))},
        ]
        out: list[tuple[str, int, Mapping[str, Any]]] = [(TOPIC_TOWER, 0, {"deletions": [], "entities": [ent]})]
        if base_pose is not None:
            t = np.asarray(base_pose, float)
            tf = {
                "timestamp": time_msg(0),
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": BASE_FRAME,
                "translation": vec3(t[:3, 3]),
                "rotation": quat(rotation_to_quat_xyzw(t[:3, :3])),
            }
            out.append((TOPIC_TF, 0, tf))
        self._write_all(out)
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
        self._check_open()
        k = self.n_trials
        t0 = (k + 1) * TRIAL_PERIOD_NS
        out: list[tuple[str, int, Mapping[str, Any]]] = []  # written together at the end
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
            lines.append(line_primitive(LINE_LIST, seg, _TREE_COLORS[i % len(_TREE_COLORS)], 1.0))
        if lines:
            out.append(_scene_update(TOPIC_TREES, "trees", t0, lines=lines))
        else:
            out.append(_deletion(TOPIC_TREES, "trees", t0))

        probes = extra.get("bas_probes")
        if probes is not None and len(probes):
            pts = _to_world(problem, np.asarray(probes, float))
            size = vec3((0.008, 0.008, 0.008))
            spheres = [{"pose": pose(p), "size": size, "color": rgba((0.9, 0.1, 0.6, 0.8))} for p in pts]
            out.append(_scene_update(TOPIC_PROBES, "bas_probes", t0, spheres=spheres))
        else:
            out.append(_deletion(TOPIC_PROBES, "bas_probes", t0))

        ell = extra.get("ellipsoid")
        sphere = _ellipsoid_sphere(ell) if ell else None
        if sphere is not None:
            ent = scene_entity("ellipsoid", t0, spheres=[sphere])
            ent["metadata"] = [
                {"key": k_, "value": repr(float(ell[k_]))} for k_ in ("c_best", "c_min") if ell.get(k_) is not None
            ]
            out.append((TOPIC_ELLIPSOID, t0, {"deletions": [], "entities": [ent]}))
        else:
            out.append(_deletion(TOPIC_ELLIPSOID, "ellipsoid", t0))

        path = getattr(result, "path", None)
        ee = metrics.get("ee_path")
        if ee is None and path is not None and len(path):
            ee = _to_world(problem, np.asarray(path, float))
        if ee is not None and len(ee) >= 2:
            color = (0.1, 0.8, 0.2, 1.0) if getattr(result, "success", False) else (0.9, 0.2, 0.2, 1.0)
            strip = line_primitive(LINE_STRIP, np.asarray(ee, float), color, 4.0)
            out.append(_scene_update(TOPIC_PATH, "path", t0, lines=[strip]))
        else:
            out.append(_deletion(TOPIC_PATH, "path", t0))

        joints = metrics.get("joint_path")
        if joints is None and path is not None and len(path) and problem is not None:
            joints = np.asarray(problem.to_joints_batch(np.asarray(path, float)))
        joints = [] if joints is None else np.asarray(joints, float)
        names = list(meta.get("joint_names", DEFAULT_JOINT_NAMES))
        step = (TRIAL_PERIOD_NS // 2) // max(1, len(joints))
        for i, q in enumerate(joints):
            ns = t0 + i * step
            msg = {
                "header": {"stamp": time_msg(ns), "frame_id": BASE_FRAME},
                "name": names[: len(q)],
                "position": q,
                "velocity": [],
                "effort": [],
            }
            out.append((TOPIC_JOINTS, ns, msg))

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
        out.append((TOPIC_SUMMARY, t0, summary))
        self._write_all(out)
        self.n_trials += 1
        self.flush()
        return k

    def _write_all(self, messages: list[tuple[str, int, Mapping[str, Any]]]) -> None:
        """Encode every message first, then add them: an encoding error leaves nothing of the trial."""
        self._check_open()
        encoded = [
            (topic, ns, json.dumps(jsonable(msg), separators=(",", ":"), allow_nan=False).encode())
            for topic, ns, msg in messages
        ]
        for topic, ns, data in encoded:
            self._writer.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns, sequence=self._seq)
            self._seq += 1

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


def _scene_update(topic: str, eid: str, ns: int, **prims: list[dict[str, Any]]) -> tuple[str, int, dict[str, Any]]:
    return topic, ns, {"deletions": [], "entities": [scene_entity(eid, ns, **prims)]}


def _deletion(topic: str, eid: str, ns: int) -> tuple[str, int, dict[str, Any]]:
    # removes the previous trial's entity so stale diagnostics are not shown with this trial
    return topic, ns, {"deletions": [{"timestamp": time_msg(ns), "type": 0, "id": eid}], "entities": []}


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
    if center.shape != (3,) or radii.shape != (3,) or not (np.isfinite(center).all() and np.isfinite(radii).all()):
        return None
    rot = np.asarray(ell.get("rotation", np.eye(3)), float)
    if np.linalg.det(rot) < 0:  # an SVD-built frame can be a reflection; the shape is symmetric
        rot = rot.copy()
        rot[:, 2] *= -1
    return {
        "pose": pose(center, rotation_to_quat_xyzw(rot)),
        "size": vec3(2.0 * radii),
        "color": rgba((0.95, 0.8, 0.1, 0.15)),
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


# --------------------------------------------------------------------------- one file per attempt
def _attempt_index(path: Path, stem: str) -> int | None:
    """0 for ``<stem>.mcap``, ``n`` for ``<stem>.<n>.mcap``, None for any other name."""
    if path.name == f"{stem}.mcap":
        return 0
    m = re.fullmatch(re.escape(stem) + r"\.([1-9][0-9]*)\.mcap", path.name)
    return int(m.group(1)) if m else None


def recording_files(directory: str | Path, stem: str = "trials") -> list[Path]:
    """The recordings of a run directory in attempt order: ``trials.mcap``, ``trials.1.mcap``, …"""
    root = Path(directory)
    if not root.is_dir():
        return []
    found = [(i, p) for p in root.glob(f"{stem}*.mcap") if (i := _attempt_index(p, stem)) is not None]
    return [p for _, p in sorted(found)]


def attempt_path(directory: str | Path, stem: str = "trials") -> Path:
    """The file a new attempt records into: ``trials.mcap``, else the one numbered after the last existing
    attempt (a gap left by a deleted file is not reused, so attempt order stays file order)."""
    indices = [_attempt_index(p, stem) or 0 for p in recording_files(directory, stem)]
    name = f"{stem}.mcap" if not indices else f"{stem}.{max(indices) + 1}.mcap"
    return Path(directory) / name
