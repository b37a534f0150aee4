"""MCAP recording of benchmark trials for Foxglove (JSON messages with hand-written jsonschema schemas).

Timeline: log times are real. A trial starts at its wall-clock start (the record's ``started_at``), or,
when the previous trial's playback has not ended by then, right after it (so trials never overlap and the
file stays in time order); a trial without ``started_at`` follows the previous one, the first at
:data:`EPOCH_NS` (2000-01-01T00:00:00Z, the documented epoch of synthetic recordings). Within a trial:

* at its start ``t0``: the planner's diagnostics and the summary, and the robot at the start configuration;
* from ``t0 + time_s`` (the planning time): the robot moving along the timed executable trajectory
  (``joint_trajectory`` at ``joint_trajectory_t``: TOPP-RA where the trial was executed, the
  constant-speed timing of :func:`towerbench.metrics.constant_speed_times` otherwise), sampled at its rows,
  at most :data:`PLAYBACK_HZ` per second; it then holds the goal for :data:`HOLD_NS`.

Every scene entity keeps a fixed id across trials, so a trial's entities replace the previous trial's;
an entity a trial lacks (e.g. no ellipsoid) is deleted at that trial's start.

Topics (schema in parentheses):

* ``/tower`` (``foxglove.SceneUpdate``), once: cubes for boxes (members, plates), cylinders for bolts, in
  frame ``world``.
* ``/robot`` (``foxglove.SceneUpdate``), once: one frame-locked entity per robot link holding the link's
  collision primitives (capsules as a cylinder and two spheres) in the link's own frame, so Foxglove's 3D
  panel draws the arm wherever ``/tf`` puts the links.
* ``/tf`` (``foxglove.FrameTransforms``): the robot's kinematic tree by URDF link name, ``world`` →
  ``mount`` → ``platform`` → (``upper_gripper``, ``base_link`` → ``link1`` → … → ``link6`` → ``tool``); the
  static part with the scene and at every trial's start, the arm links at every trajectory sample.
  ``tool``'s origin is the tool tip (the ``ee_path`` point).
* ``/trial/trees`` (``foxglove.SceneUpdate``): one LINE_LIST (type 2) per tree, a segment parent→child
  per non-root node.
* ``/trial/bas_probes`` (``foxglove.SceneUpdate``): spheres at the BAS antenna probes.
* ``/trial/ellipsoid`` (``foxglove.SceneUpdate``): the informed-sampling ellipsoid as a sphere scaled by
  the radii and rotated (3-D, i.e. task space, only); ``c_best``/``c_min`` in the entity metadata.
* ``/trial/path`` (``foxglove.SceneUpdate``): LINE_STRIP (type 0) of the tool-tip path (green if
  successful, red otherwise).
* ``/trial/joint_states`` (``sensor_msgs/JointState``, JSON with the ROS field names): the joint vector at
  every trajectory sample (the same times as ``/tf``).
* ``/trial/summary`` (``towerbench/TrialSummary``): meta, status, timings, scalar metrics, the playback
  start and duration.

All positions are world-frame metres. Joint-space trees, probes and paths are drawn at their tool-tip
positions (through ``problem.ee_position``). Each :meth:`Recorder.trial` ends with ``Writer.flush()``, so
a killed run leaves a file whose flushed trials :func:`read_messages` recovers with the non-seeking reader.
A trial's messages are built first and written together, so an interruption while a trial is being
recorded (SIGTERM turned into an exception) leaves no half trial, and :meth:`Recorder.close` in a
``finally:`` still finishes a valid file. The scene is written with the first trial (at its log time, so
the timeline does not start years earlier), or at :meth:`Recorder.close` if no trial came.

A recorder never overwrites a recording: a resumed run records into a new file per attempt
(:func:`attempt_path`: ``trials.mcap``, ``trials.1.mcap``, …), and :func:`recording_files` lists them in
attempt order. Message schemas and builders live in :mod:`towerbench.experiment.recording_messages`; the
Foxglove layout ``docs/foxglove_layout.json`` opens the 3D panel on these topics.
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

from towerbench.experiment.recording_messages import (
    BASE_FRAME,
    DEFAULT_JOINT_NAMES,
    LINE_LIST,
    LINE_STRIP,
    SCHEMAS,
    TOPIC_ELLIPSOID,
    TOPIC_JOINTS,
    TOPIC_PATH,
    TOPIC_PROBES,
    TOPIC_ROBOT,
    TOPIC_SCHEMAS,
    TOPIC_SUMMARY,
    TOPIC_TF,
    TOPIC_TOWER,
    TOPIC_TREES,
    frame_transform,
    jsonable,
    line_primitive,
    pose,
    rgba,
    rotation_to_quat_xyzw,
    scene_entity,
    time_msg,
    vec3,
)
from towerbench.experiment.recording_robot import (
    arm_frames,
    first_given,
    playback_indices,
    robot_entities,
    start_ns,
    static_frames,
    trial_trajectory,
)

log = logging.getLogger(__name__)

#: Log time of the first trial that has no wall-clock start (2000-01-01T00:00:00Z), in ns.
EPOCH_NS = 946_684_800_000_000_000
#: How long a trial's last pose is held before the next trial may start (ns).
HOLD_NS = 500_000_000

_TREE_COLORS = ((0.15, 0.45, 0.95, 0.6), (0.95, 0.45, 0.15, 0.6), (0.3, 0.75, 0.3, 0.6))
_FASTENER = (0.25, 0.25, 0.28, 1.0)
_KIND_COLORS = {
    "bolt": _FASTENER,
    "bolt_head": _FASTENER,
    "bolt_shank": _FASTENER,
    "nut": _FASTENER,
    "plate": (0.55, 0.55, 0.6, 1.0),
}
#: Bulky record fields left out of the summary's ``meta`` and ``metrics`` (they are on their own topics).
_BULKY = ("joint_path", "ee_path", "joint_trajectory", "joint_trajectory_t")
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
        #: Earliest log time of the next trial (ns): the end of the previous trial's playback and hold.
        self.cursor_ns = EPOCH_NS
        self._pending_scene: list[tuple[str, Mapping[str, Any]]] = []
        self._static_tf: list[tuple[str, str, np.ndarray]] = []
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
        """Set the static scene: the tower (``/tower``), the robot (``/robot``) and its static frames.

        The messages are written with the first trial, at its log time (or by :meth:`close`).

        Args:
            world_or_primitives: A ``World`` (its ``primitives``, ``base_pose`` and the robot's platform link
                poses are used) or an iterable of primitives with ``name``, ``kind``, ``center``,
                ``quat_xyzw`` and either ``half_extents`` (box) or ``radius`` + ``length`` (cylinder, axis =
                local z).
            base_pose: 4×4 world pose of the arm's base (MDH frame 0); defaults to the world's
                ``base_pose``. Without one, no robot and no ``/tf`` are recorded.
        """
        self._check_open()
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
        self._pending_scene = [(TOPIC_TOWER, {"deletions": [], "entities": [ent]})]
        self._static_tf = []
        if base_pose is not None:
            self._static_tf = static_frames(world_or_primitives, np.asarray(base_pose, float))
            self._pending_scene.append((TOPIC_ROBOT, {"deletions": [], "entities": robot_entities(0)}))

    def _scene_messages(self, ns: int) -> list[tuple[str, int, Mapping[str, Any]]]:
        """The pending scene stamped at ``ns`` (and the static frames), once."""
        out: list[tuple[str, int, Mapping[str, Any]]] = []
        for topic, msg in self._pending_scene:
            for e in msg["entities"]:
                e["timestamp"] = time_msg(ns)
            out.append((topic, ns, msg))
        if self._pending_scene and self._static_tf:
            out.append((TOPIC_TF, ns, {"transforms": [frame_transform(ns, *f) for f in self._static_tf]}))
        return out

    # -------------------------------------------------------------- trials
    def trial(
        self,
        meta: Mapping[str, Any],
        problem: Any,
        result: Any,
        metrics: Mapping[str, Any] | None = None,
    ) -> int:
        """Write one trial's messages on the timeline (see the module docstring) and flush.

        Args:
            meta: Identifies the trial (planner, region, query, run, seed, space, …; the runner passes its
                results record, whose ``started_at`` places the trial on the timeline and whose
                ``joint_trajectory_t``/``joint_trajectory_timing`` time the playback); stored in the summary
                without the bulky paths.
            problem: The ``PlanningProblem`` (``dim``, ``ee_position``, ``to_joints_batch``); may be None
                when every point is already a 3-D world position and ``metrics`` has ``joint_path``.
            result: A ``PlanResult``; ``extra`` may hold ``trees`` [(nodes, parents), …], ``bas_probes``
                (points) and ``ellipsoid`` {center, rotation, radii, c_best, c_min}.
            metrics: A ``PathMetrics`` or its ``to_dict()`` (``ee_path`` is drawn and ``joint_trajectory``,
                else ``joint_path``, is played back when present; other fields go to the summary).

        Returns:
            The trial's index ``k`` (in call order).
        """
        self._check_open()
        k = self.n_trials
        t0 = max(start_ns(meta.get("started_at")) or self.cursor_ns, self.cursor_ns)
        out = self._scene_messages(t0)  # written together at the end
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

        joints, times, timing = trial_trajectory(meta, metrics, problem, path)
        names = list(meta.get("joint_names", DEFAULT_JOINT_NAMES))
        t_play = t0 + max(0, round(float(getattr(result, "time_s", 0.0) or 0.0) * 1e9))
        end = t_play
        for i in playback_indices(times):
            ns = t0 if i == 0 else t_play + round(float(times[i]) * 1e9)
            end = max(end, ns)
            out += self._robot_sample(ns, joints[i], names, static=i == 0)
        if len(joints) and t_play > t0:  # the start configuration again when it starts moving
            out += self._robot_sample(t_play, joints[0], names, static=False)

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
            "n_waypoints": len(
                waypoints if (waypoints := first_given(metrics.get("joint_path"))) is not None else joints
            ),
            "metrics": {m: v for m, v in metrics.items() if m not in _BULKY},
            "playback_start": time_msg(t_play),
            "playback_duration_s": float(times[-1]) if len(times) else 0.0,
            "trajectory_timing": timing,
        }
        out.append((TOPIC_SUMMARY, t0, summary))
        self._write_all(sorted(out, key=lambda m: m[1]))  # stable: ties keep build order
        self._pending_scene = []
        self.cursor_ns = end + HOLD_NS
        self.n_trials += 1
        self.flush()
        return k

    def _robot_sample(
        self, ns: int, q: np.ndarray, names: list[str], static: bool
    ) -> list[tuple[str, int, Mapping[str, Any]]]:
        """``/tf`` (arm links; with the static frames when ``static``) and ``/trial/joint_states`` at ``ns``."""
        out: list[tuple[str, int, Mapping[str, Any]]] = []
        if self._static_tf and len(q) == 6:
            frames = (self._static_tf if static else []) + arm_frames(q)
            out.append((TOPIC_TF, ns, {"transforms": [frame_transform(ns, *f) for f in frames]}))
        msg = {
            "header": {"stamp": time_msg(ns), "frame_id": BASE_FRAME},
            "name": names[: len(q)],
            "position": q,
            "velocity": [],
            "effort": [],
        }
        out.append((TOPIC_JOINTS, ns, msg))
        return out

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
        """Write a scene no trial carried, finish the MCAP file (summary, index, footer) and close it; idempotent."""
        if self._closed:
            return
        try:
            if self._pending_scene:
                self._write_all(self._scene_messages(self.cursor_ns))
                self._pending_scene = []
        finally:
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


# --------------------------------------------------------------------------- robot frames and geometry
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
