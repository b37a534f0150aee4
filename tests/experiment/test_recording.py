"""MCAP recorder tests on synthetic primitives, trees and paths (no world or planner needed)."""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
import signal
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from towerbench.experiment import recording as rec
from towerbench.experiment import recording_messages as rmsg
from towerbench.experiment import recording_robot as rrobot
from towerbench.planner import PlanResult, Status


@dataclass(frozen=True)
class Box:
    name: str
    kind: str
    member: str
    center: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    half_extents: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    name: str
    kind: str
    member: str
    center: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    radius: float
    length: float


class JointProblem:
    """A stand-in joint-space problem: the 'tool tip' is a fixed linear map of q."""

    space = "joint"
    dim = 6
    _A = np.arange(18, dtype=float).reshape(3, 6) / 50.0

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        return self._A @ np.asarray(q, float)

    def to_joints_batch(self, xs: np.ndarray) -> np.ndarray:
        return np.atleast_2d(np.asarray(xs, float)).copy()


def primitives() -> list[Any]:
    return [
        Box("leg_0", "angle", "leg", (0.0, 0.0, 1.0), (0, 0, 0, 1), (0.02, 0.003, 1.0)),
        Box("brace_3", "angle", "brace", (0.5, 0.0, 0.5), (0, 0.3826834, 0, 0.9238795), (0.4, 0.02, 0.003)),
        Box("plate_1", "plate", "plate", (0.0, 0.1, 0.8), (0, 0, 0, 1), (0.05, 0.05, 0.004)),
        Cylinder("bolt_7", "bolt", "leg", (0.01, 0.0, 0.9), (0.7071068, 0, 0, 0.7071068), 0.008, 0.03),
    ]


def base_pose() -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    t[:3, 3] = (0.3, -0.2, 1.1)
    return t


def tree(rng: np.random.Generator, n: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    nodes = rng.uniform(-1, 1, (n, dim))
    parents = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)])
    return nodes, parents


def task_result(rng: np.random.Generator) -> tuple[PlanResult, dict[str, Any]]:
    rot = Rotation.from_euler("xyz", (10, 20, 30), degrees=True).as_matrix()
    path = rng.uniform(-1, 1, (5, 3))
    result = PlanResult(
        True,
        Status.EXACT,
        path=path,
        time_s=0.42,
        first_solution_time_s=0.2,
        iterations=120,
        tree_sizes=[12, 9],
        progress=[(0.2, 1.5), (0.4, 1.2)],
        cost=1.2,
        extra={
            "trees": [tree(rng, 12, 3), tree(rng, 9, 3)],
            "bas_probes": rng.uniform(-1, 1, (7, 3)),
            "ellipsoid": {
                "center": [0.1, 0.2, 0.3],
                "rotation": rot,
                "radii": [0.6, 0.25, 0.25],
                "c_best": 1.2,
                "c_min": 0.8,
            },
        },
    )
    metrics = {
        "cost_cm": 120.0,
        "min_manipulability": 0.004,
        "joint_path": rng.uniform(-1, 1, (5, 6)).tolist(),
        "ee_path": path.tolist(),
        "min_clearance_m": float("nan"),  # must become null, not NaN (invalid JSON)
    }
    return result, metrics


META = {"planner": "bbirrt", "region": 2, "query": 0, "run": 0, "seed": 1, "space": "task"}


def write_three(r: rec.Recorder, rng: np.random.Generator) -> dict[str, Any]:
    """Scene + a task-space success, a failure without diagnostics, a joint-space success."""
    r.scene(primitives(), base_pose())
    res1, met1 = task_result(rng)
    r.trial(META, None, res1, met1)
    r.trial({**META, "run": 1}, None, PlanResult(False, Status.TIMEOUT, time_s=5.0, iterations=900), None)
    jt = [tree(rng, 6, 6)]
    jpath = rng.uniform(-1, 1, (4, 6))
    res3 = PlanResult(True, Status.EXACT, path=jpath, time_s=0.3, iterations=40, extra={"trees": jt})
    r.trial({**META, "space": "joint", "run": 2}, JointProblem(), res3, None)
    return {"res1": res1, "met1": met1, "jtree": jt[0], "jpath": jpath}


def schemas_of(path: Path) -> dict[str, dict[str, Any]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {s.name: json.loads(s.data) for s in summary.schemas.values()}


def expected_counts(n_joint_states: int, trials: int = 3) -> Counter:
    """Messages of a file whose scene has a base pose: the robot samples are ``/tf`` and joint states alike
    (one ``/tf`` more: the scene's static frames)."""
    c = Counter({rec.TOPIC_TOWER: 1, rec.TOPIC_ROBOT: 1, rec.TOPIC_TF: 1 + n_joint_states})
    c[rec.TOPIC_JOINTS] = n_joint_states
    for t in (rec.TOPIC_TREES, rec.TOPIC_PROBES, rec.TOPIC_ELLIPSOID, rec.TOPIC_PATH, rec.TOPIC_SUMMARY):
        c[t] = trials
    return c


def test_round_trip_counts_schemas_and_geometry(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with rec.Recorder(path) as r:
        data = write_three(r, np.random.default_rng(0))
    msgs = list(rec.read_messages(path))
    assert Counter(m[0] for m in msgs) == expected_counts((5 + 1) + 0 + (4 + 1))
    schemas = schemas_of(path)
    assert set(schemas) == set(rec.SCHEMAS)
    for name, s in schemas.items():
        jsonschema.Draft202012Validator.check_schema(s)
        assert s == json.loads(json.dumps(rec.SCHEMAS[name]))
    for topic, schema_name, _, payload in msgs:
        assert schema_name == rec.TOPIC_SCHEMAS[topic]
        jsonschema.validate(payload, schemas[schema_name])
    by: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for topic, _, t, payload in msgs:
        by.setdefault(topic, []).append((t, payload))

    tower = by[rec.TOPIC_TOWER][0][1]["entities"][0]
    assert len(tower["cubes"]) == 3 and len(tower["cylinders"]) == 1
    assert tower["cubes"][1]["size"] == pytest.approx({"x": 0.8, "y": 0.04, "z": 0.006})
    assert tower["cubes"][1]["pose"]["orientation"]["y"] == pytest.approx(0.3826834)
    assert tower["cylinders"][0]["size"] == pytest.approx({"x": 0.016, "y": 0.016, "z": 0.03})
    tf = by[rec.TOPIC_TF][0][1]["transforms"][0]  # the scene's static frames: world -> base_link here
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == (rmsg.WORLD_FRAME, rec.BASE_FRAME)
    q = [tf["rotation"][k] for k in "xyzw"]
    assert np.allclose(Rotation.from_quat(q).as_matrix(), base_pose()[:3, :3])
    assert [tf["translation"][k] for k in "xyz"] == pytest.approx([0.3, -0.2, 1.1])

    # no started_at: the first trial at the documented epoch, each next one after the previous one's playback
    summaries = by[rec.TOPIC_SUMMARY]
    starts = [t for t, _ in summaries]
    assert starts[0] == rec.EPOCH_NS and by[rec.TOPIC_TOWER][0][0] == rec.EPOCH_NS
    for k in range(2):
        last = max(t for t, _ in by[rec.TOPIC_JOINTS] if t < starts[k + 1])
        assert starts[k + 1] >= last + rec.HOLD_NS
    assert [s["trial"] for _, s in summaries] == [0, 1, 2]
    assert summaries[0][1]["metrics"]["min_clearance_m"] is None
    assert summaries[1][1]["status"] == "timeout" and summaries[1][1]["success"] is False
    # the first trial's robot: the start during planning (0.42 s), then the waypoints at constant speed
    js_times = [t for t, _ in by[rec.TOPIC_JOINTS] if t < starts[1]]
    play = summaries[0][1]["playback_start"]
    assert js_times[:2] == [starts[0], starts[0] + 420_000_000] == [starts[0], play["sec"] * 10**9 + play["nsec"]]
    assert summaries[0][1]["trajectory_timing"] == "constant_speed"

    # trees: one LINE_LIST per tree, segment i = (parent, child) of every non-root node
    trees0 = by[rec.TOPIC_TREES][0][1]["entities"][0]["lines"]
    assert [ln["type"] for ln in trees0] == [rec.LINE_LIST, rec.LINE_LIST]
    for line, (nodes, parents) in zip(trees0, data["res1"].extra["trees"], strict=True):
        pts = np.array([[p["x"], p["y"], p["z"]] for p in line["points"]])
        child = np.flatnonzero(parents >= 0)
        assert np.allclose(pts[0::2], nodes[parents[child]]) and np.allclose(pts[1::2], nodes[child])
    # joint-space tree: drawn at the problem's tool-tip positions
    jl = by[rec.TOPIC_TREES][2][1]["entities"][0]["lines"][0]
    nodes, parents = data["jtree"]
    want = np.array([JointProblem().ee_position(nodes[i]) for i in range(1, len(nodes))])
    assert np.allclose([[p["x"], p["y"], p["z"]] for p in jl["points"][1::2]], want)

    probes = by[rec.TOPIC_PROBES][0][1]["entities"][0]["spheres"]
    assert len(probes) == 7
    ell = by[rec.TOPIC_ELLIPSOID][0][1]["entities"][0]["spheres"][0]
    assert [ell["size"][k] for k in "xyz"] == pytest.approx([1.2, 0.5, 0.5])
    qe = [ell["pose"]["orientation"][k] for k in "xyzw"]
    assert np.allclose(Rotation.from_quat(qe).as_matrix(), data["res1"].extra["ellipsoid"]["rotation"])
    path_line = by[rec.TOPIC_PATH][0][1]["entities"][0]["lines"][0]
    assert path_line["type"] == rec.LINE_STRIP and len(path_line["points"]) == 5
    # the failed trial deletes the previous trial's entities instead of leaving them on screen
    for topic, eid in (
        (rec.TOPIC_TREES, "trees"),
        (rec.TOPIC_PATH, "path"),
        (rec.TOPIC_ELLIPSOID, "ellipsoid"),
    ):
        upd = by[topic][1][1]
        assert upd["entities"] == [] and upd["deletions"][0]["id"] == eid
    js = by[rec.TOPIC_JOINTS]
    assert js[0][1]["name"] == list(rec.DEFAULT_JOINT_NAMES)
    assert js[0][1]["position"] == pytest.approx(data["met1"]["joint_path"][0])
    assert js[-1][1]["position"] == pytest.approx(data["jpath"][-1])


def test_crashed_file_is_recoverable(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    r = rec.Recorder(path)
    try:
        rng = np.random.default_rng(1)
        r.scene(primitives(), base_pose())
        for k in range(2):
            res, met = task_result(rng)
            r.trial({**META, "run": k}, None, res, met)
        crashed = tmp_path / "crashed.mcap"
        shutil.copyfile(path, crashed)  # the state a killed process leaves: never finished
        torn = tmp_path / "torn.mcap"
        shutil.copyfile(path, torn)
        with open(torn, "ab") as f:  # plus half a record written when the kill came
            f.write(b"\x06" + (1000).to_bytes(8, "little") + b"\x00" * 40)
    finally:
        r.close()
    with open(crashed, "rb") as f, pytest.raises(Exception):  # noqa: B017 - the seeking reader needs a footer
        make_reader(f).get_summary()
    for f in (crashed, torn):
        msgs = list(rec.read_messages(f, recover=True))
        counts = Counter(m[0] for m in msgs)
        assert counts == expected_counts(12, trials=2)
        assert [p["trial"] for t, _, _, p in msgs if t == rec.TOPIC_SUMMARY] == [0, 1]
    # the finished file holds the same messages
    assert len(list(rec.read_messages(path))) == len(list(rec.read_messages(crashed, recover=True)))


def test_close_is_idempotent_and_final(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    r = rec.Recorder(path, compression="none")
    r.scene(primitives(), None)  # no base pose: no /tf message
    r.close()
    r.close()
    with pytest.raises(RuntimeError, match="closed"):
        r.trial(META, None, PlanResult(False, Status.TIMEOUT), None)
    assert Counter(m[0] for m in rec.read_messages(path)) == Counter({rec.TOPIC_TOWER: 1})
    with pytest.raises(ValueError, match="compression"):
        rec.Recorder(tmp_path / "b.mcap", compression="brotli")


def test_joint_space_points_need_a_problem(tmp_path: Path) -> None:
    with rec.Recorder(tmp_path / "c.mcap") as r:
        res = PlanResult(
            True, Status.EXACT, path=np.zeros((2, 6)), extra={"trees": [tree(np.random.default_rng(0), 3, 6)]}
        )
        with pytest.raises(ValueError, match="need a problem"):
            r.trial(META, None, res, None)


def test_rotation_to_quat_round_trip() -> None:
    rots = Rotation.random(200, random_state=np.random.default_rng(5))
    mats = list(rots.as_matrix()) + [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    for m in mats:
        q = rec.rotation_to_quat_xyzw(m)
        assert q[3] >= 0 and np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(Rotation.from_quat(q).as_matrix(), m, atol=1e-9)


def test_runner_style_call_with_path_metrics_and_record_meta(tmp_path: Path) -> None:
    from towerbench.metrics import PathMetrics

    rng = np.random.default_rng(2)
    res, met = task_result(rng)
    pm = PathMetrics(
        cost_cm=12.5,
        joint_length_rad=1.0,
        smoothness=0.2,
        min_manipulability=0.003,
        mean_manipulability=0.01,
        min_clearance_m=0.02,
        joint_path=met["joint_path"],
        ee_path=met["ee_path"],
    )
    record = {**META, "joint_path": met["joint_path"], "ee_path": met["ee_path"], "status": "exact"}
    path = tmp_path / "r.mcap"
    with rec.Recorder(path) as r:
        r.scene(primitives(), base_pose())
        assert r.trial(record, None, res, pm) == 0
    msgs = list(rec.read_messages(path))
    summary = next(p for t, _, _, p in msgs if t == rec.TOPIC_SUMMARY)
    assert summary["metrics"]["cost_cm"] == 12.5 and "joint_path" not in summary["metrics"]
    assert "joint_path" not in summary["meta"] and summary["meta"]["planner"] == "bbirrt"
    assert sum(t == rec.TOPIC_JOINTS for t, *_ in msgs) == len(met["joint_path"]) + 1  # + the start, held


# --------------------------------------------------------------------------- resume and interruption
class SigtermDuringFK(JointProblem):
    """A joint-space problem that delivers SIGTERM to this process when it maps the path (marked 9.0).

    The trees are mapped (and, without buffering, would be written) before the path.
    """

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        if np.any(np.asarray(q) == 9.0):
            os.kill(os.getpid(), signal.SIGTERM)
        return super().ee_position(q)


class Terminated(Exception):
    """What a SIGTERM handler raises, like the runner's (SIGTERM handled as SIGINT)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


def test_sigterm_mid_trial_then_close_leaves_a_finished_file_without_the_half_trial(tmp_path: Path) -> None:
    path = tmp_path / "trials.mcap"
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        r = rec.Recorder(path)
        try:
            r.scene(primitives(), base_pose())
            res, met = task_result(np.random.default_rng(3))
            r.trial(META, None, res, met)
            half = PlanResult(
                True, Status.EXACT, path=np.full((3, 6), 9.0), extra={"trees": [tree(np.random.default_rng(4), 5, 6)]}
            )
            with pytest.raises(Terminated):
                r.trial({**META, "run": 1, "space": "joint"}, SigtermDuringFK(), half, None)
        finally:
            r.close()
            r.close()  # a second close (e.g. the runner's and a context manager's) is a no-op
    finally:
        signal.signal(signal.SIGTERM, previous)
    with open(path, "rb") as f:  # the seeking reader needs the summary and footer that close() wrote
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == sum(expected_counts(6, trials=1).values())
    msgs = list(rec.read_messages(path))
    assert [p["trial"] for t, _, _, p in msgs if t == rec.TOPIC_SUMMARY] == [0]
    assert sum(m[0] == rec.TOPIC_TREES for m in msgs) == 1  # the interrupted trial's trees were never written


def test_a_recording_is_never_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "trials.mcap"
    with rec.Recorder(path) as r:
        r.scene(primitives(), base_pose())
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="trials.mcap"):
        rec.Recorder(path)
    assert path.read_bytes() == before
    with rec.Recorder(path, overwrite=True) as r:
        pass
    assert path.read_bytes() != before and list(rec.read_messages(path)) == []


def test_one_file_per_attempt_keeps_every_attempts_trials(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    assert rec.recording_files(run_dir) == [] and rec.attempt_path(run_dir) == run_dir / "trials.mcap"
    rng = np.random.default_rng(6)
    for attempt in range(3):  # a run killed twice and resumed: each attempt records into its own file
        with rec.Recorder(rec.attempt_path(run_dir)) as r:
            r.scene(primitives(), base_pose())
            res, met = task_result(rng)
            r.trial({**META, "run": attempt}, None, res, met)
    files = rec.recording_files(run_dir)
    assert [f.name for f in files] == ["trials.mcap", "trials.1.mcap", "trials.2.mcap"]
    runs = [p["meta"]["run"] for f in files for t, _, _, p in rec.read_messages(f) if t == rec.TOPIC_SUMMARY]
    assert runs == [0, 1, 2]
    # numeric attempt order, other names ignored, a gap is not reused
    for name in ("trials.10.mcap", "trials.x.mcap", "other.mcap", "trials.01.mcap"):
        (run_dir / name).write_bytes(b"")
    (run_dir / "trials.1.mcap").unlink()
    assert [f.name for f in rec.recording_files(run_dir)] == ["trials.mcap", "trials.2.mcap", "trials.10.mcap"]
    assert rec.attempt_path(run_dir).name == "trials.11.mcap"


# --------------------------------------------------------------------------- the robot on a real timeline
def test_trials_start_at_their_wall_clock_start_and_never_overlap(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    q = np.linspace(0.0, 1.0, 30)[:, None] * np.ones(6)  # 1 rad per joint: 1 s at half joint 1's 2 rad/s
    when = ["2026-12-15T20:30:00.000+00:00", "2026-12-15T20:30:00.500+00:00", "2026-12-15T20:31:00.000+00:00"]
    with rec.Recorder(path) as r:
        r.scene(primitives(), base_pose())
        for k, started in enumerate(when):
            res = PlanResult(True, Status.EXACT, path=np.zeros((2, 3)), time_s=0.25)
            r.trial({**META, "run": k, "started_at": started}, None, res, {"joint_trajectory": q.tolist()})
    msgs = list(rec.read_messages(path))
    starts = [ns for t, _, ns, _ in msgs if t == rec.TOPIC_SUMMARY]
    real = [round(dt.datetime.fromisoformat(w).timestamp() * 1e9) for w in when]
    assert starts[0] == real[0] and starts[2] == real[2]  # real times
    first_end = max(ns for t, _, ns, _ in msgs if t == rec.TOPIC_JOINTS and ns < starts[1])
    assert starts[1] == first_end + rec.HOLD_NS > real[1]  # pushed behind the first trial's playback
    assert min(ns for _, _, ns, _ in msgs) == real[0]  # the scene rides with the first trial: no 1970, no gap
    # playback at most PLAYBACK_HZ, always including the last row
    play = [ns for t, _, ns, _ in msgs if t == rec.TOPIC_JOINTS and real[2] + 250_000_000 <= ns]
    assert np.diff(play).min() >= 1e9 / rrobot.PLAYBACK_HZ * 0.99
    last = next(p for t, _, ns, p in reversed(msgs) if t == rec.TOPIC_JOINTS)
    assert last["position"] == pytest.approx(q[-1])


def test_recorded_frames_compose_to_the_tool_tip_and_the_robot_is_drawn_in_them(tmp_path: Path) -> None:
    from towerbench import robot as rb
    from towerbench.robot.geometry import LINK_NAMES
    from towerbench.robot.mdh import UPPER_ARM

    rng = np.random.default_rng(7)
    q = rng.uniform(-1.5, 1.5, (3, 6))
    path = tmp_path / "f.mcap"
    with rec.Recorder(path) as r:
        r.scene(primitives(), base_pose())
        r.trial(META, None, PlanResult(True, Status.EXACT, path=np.zeros((2, 3)), time_s=0.1), {"joint_path": q})
    msgs = list(rec.read_messages(path))
    frames: dict[str, tuple[str, np.ndarray]] = {}
    tips = []
    for topic, _, _, payload in msgs:
        if topic != rec.TOPIC_TF:
            continue
        for tf in payload["transforms"]:
            t = np.eye(4)
            t[:3, :3] = Rotation.from_quat([tf["rotation"][k] for k in "xyzw"]).as_matrix()
            t[:3, 3] = [tf["translation"][k] for k in "xyz"]
            frames[tf["child_frame_id"]] = (tf["parent_frame_id"], t)
        if "tool" in frames:
            pose, child = np.eye(4), "tool"
            while child != rmsg.WORLD_FRAME:
                parent, t = frames[child]
                pose, child = t @ pose, parent
            tips.append(pose)
    want = [base_pose() @ rb.fk(x) for x in (q[0], q[0], q[1], q[2])]  # the start held while planning
    assert np.allclose(tips, want, atol=1e-9)
    robot = next(p for t, _, _, p in msgs if t == rec.TOPIC_ROBOT)["entities"]
    assert {e["frame_id"] for e in robot} == {n for n in LINK_NAMES if n != "mount"}
    assert all(e["frame_locked"] for e in robot)
    link2 = next(e for e in robot if e["frame_id"] == "link2")
    assert len(link2["cylinders"]) == 1 and len(link2["spheres"]) == 2  # a capsule: cylinder + round ends
    assert link2["cylinders"][0]["size"]["z"] == pytest.approx(UPPER_ARM)


def test_foxglove_layout_opens_the_3d_panel_on_the_recorded_topics() -> None:
    layout = json.loads((Path(__file__).parents[2] / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]

    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert set(leaves(layout["layout"])) == set(panels)
    three_d = next(cfg for pid, cfg in panels.items() if pid.startswith("3D!"))
    scene = {rec.TOPIC_TOWER, rec.TOPIC_ROBOT, rec.TOPIC_TREES, rec.TOPIC_PROBES, rec.TOPIC_ELLIPSOID, rec.TOPIC_PATH}
    assert {t for t, v in three_d["topics"].items() if v["visible"]} == scene
    assert scene <= {t for t, s in rec.TOPIC_SCHEMAS.items() if s == "foxglove.SceneUpdate"}
    assert three_d["followTf"] == rec.BASE_FRAME
