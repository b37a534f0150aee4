"""Executable trajectories and the robot in Foxglove, checked on one small real run (module fixture).

The run: region 2, query 0, seed 3, one trial each of ``ompl_rrt_connect`` (not executed: constant-speed
timing) and ``bbirrt`` (executed: TOPP-RA timing), through :class:`TrialRunner` with the tower source, in a
fresh process (OMPL's seeding is only reproducible per process; see docs/benchmark.md).
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from towerbench.experiment import recording as rec
from towerbench.experiment import recording_messages as rmsg
from towerbench.experiment.schema import TRIAL_SCHEMA

PLANNERS = (("ompl_rrt_connect", False), ("bbirrt", True))

_RUN = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from towerbench.experiment.config import RunSpec
    from towerbench.experiment.runner import TrialRunner

    for planner, execute in {planners!r}:
        spec = RunSpec(planner=planner, planner_params={{}}, region=2, space="task", time_limit=2.0,
                       stop_at_first=True, max_iterations=None, runs=1, seed=3, queries=(0,), margin=0.005,
                       query_file=None, execute=execute, record=True, progress=False)
        TrialRunner(spec, Path(sys.argv[1]) / planner).run()
    """
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("ompl", reason="the OMPL wheel is not installed")
    out = tmp_path_factory.mktemp("real_run")
    proc = subprocess.run(
        [sys.executable, "-c", _RUN.format(planners=PLANNERS), str(out)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def world() -> Any:
    from towerbench.world import World

    with World(2, margin=0.0) as w:
        yield w


def record_of(run_dir: Path, planner: str) -> dict[str, Any]:
    lines = (run_dir / planner / "results.jsonl").read_text().splitlines()
    assert len(lines) == 1
    r = json.loads(lines[0])
    jsonschema.validate(r, TRIAL_SCHEMA)
    assert r["status"] == "exact" and r["joint_trajectory"], r["status"]  # planned (an execution may fail)
    return r


def linear(q: np.ndarray, steps: int) -> np.ndarray:
    """Linear joint interpolation of the rows of ``q`` with ``steps`` sub-steps per row."""
    t = np.linspace(0.0, 1.0, steps + 1)[:-1, None]
    return np.concatenate([a + t * (b - a) for a, b in zip(q[:-1], q[1:], strict=True)] + [q[-1:]])


# ----------------------------------------------------------------------------------- executable trajectory
@pytest.mark.parametrize("planner", [p for p, _ in PLANNERS])
def test_joint_trajectory_is_the_checked_motion(run_dir: Path, world: Any, planner: str) -> None:
    from towerbench.problem import DEFAULT_MAX_SWEEP
    from towerbench.robot.sweep import edge_sweeps

    r = record_of(run_dir, planner)
    traj, waypoints = np.array(r["joint_trajectory"]), np.array(r["joint_path"])
    # the waypoints are rows of the trajectory, at its ends and in order
    assert np.allclose(traj[0], waypoints[0]) and np.allclose(traj[-1], waypoints[-1])
    rows = [int(np.argmin(np.abs(traj - w).max(axis=1))) for w in waypoints]
    assert rows == sorted(rows) and all(np.abs(traj[i] - w).max() < 1e-12 for i, w in zip(rows, waypoints, strict=True))
    # the resolution claim, rigorously: no arm point moves more than max_sweep along a linear step
    assert edge_sweeps(traj).max() <= DEFAULT_MAX_SWEEP * (1 + 1e-9)
    # and checked with the exact checker at the planning margin, linear interpolation at 4 sub-steps per row
    with type(world)(2, margin=r["margin"]) as planning_world:
        assert not planning_world.in_collision_batch(linear(traj, 4)).any()
    # the tool follows the straight segments between the ee_path points (a task-space plan)
    ee = world.ee_position(traj)
    assert np.allclose(ee[rows], r["ee_path"], atol=1e-6)
    t = np.array(r["joint_trajectory_t"])
    assert len(t) == len(traj) and t[0] == 0.0 and (np.diff(t) >= 0).all() and t[-1] > 0


#: The issue's case, frozen: the tool-tip waypoints ompl_rrt_connect returned for region 2, query 0, seed 3
#: (a valid plan: every straight tool segment passes the motion check and the dense re-check).
ISSUE_EE_PATH = [
    [1.5163048821858425, 1.381176502833888, 8.208245456729811],
    [1.7300920991344055, 1.758223847021069, 7.96344626004335],
    [1.4046266300322563, 1.5489763464240809, 8.084536450949281],
]


def test_waypoints_alone_collide_where_the_trajectory_does_not(world: Any) -> None:
    """Interpolating ``joint_path`` linearly (what a controller does) hits the tower; ``joint_trajectory`` not."""
    from towerbench.metrics import joint_trajectory
    from towerbench.problem import make_problem

    problem = make_problem(2, 0, "task", 0.005, world=world)
    path = np.array(ISSUE_EE_PATH)
    assert np.allclose(path[[0, -1]], [problem.start, problem.goal]) and problem.dense_check(path)[0]
    waypoints = problem.to_joints_batch(path)
    hits = world.in_collision_batch(linear(waypoints, 400))  # ≲ 2 mm joint steps
    assert hits.sum() > 20  # a stretch of real contact (margin 0; 86 of 801 samples when written), not a graze
    traj = joint_trajectory(problem, path)
    assert not world.in_collision_batch(linear(traj, 4)).any()


def test_timing_is_toppra_where_executed_and_constant_speed_otherwise(run_dir: Path) -> None:
    from towerbench import robot as rb
    from towerbench.metrics import CONSTANT_SPEED_FRACTION

    executed, planned = record_of(run_dir, "bbirrt"), record_of(run_dir, "ompl_rrt_connect")
    assert executed["joint_trajectory_timing"] == "toppra" and executed["executed"] is not None
    assert executed["joint_trajectory_t"][-1] == pytest.approx(executed["execution_duration_s"], rel=0.02)
    assert planned["joint_trajectory_timing"] == "constant_speed" and planned["executed"] is None
    q, t = np.array(planned["joint_trajectory"]), np.array(planned["joint_trajectory_t"])
    rate = (np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]).max(axis=0)
    assert (rate <= CONSTANT_SPEED_FRACTION * rb.VELOCITY_LIMITS * (1 + 1e-9)).all()
    assert planned["memory_mb"] is not None and planned["memory_mb"] >= 0


# ----------------------------------------------------------------------------------- Foxglove
def compose(frames: dict[str, tuple[str, np.ndarray]], child: str) -> np.ndarray:
    """World pose of ``child`` from the latest ``child -> (parent, pose in parent)`` of each frame."""
    pose = np.eye(4)
    while child != rmsg.WORLD_FRAME:
        parent, t = frames[child]
        pose = t @ pose
        child = parent
    return pose


def matrix(tf: dict[str, Any]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat([tf["rotation"][k] for k in "xyzw"]).as_matrix()
    t[:3, 3] = [tf["translation"][k] for k in "xyz"]
    return t


@pytest.mark.parametrize("planner", [p for p, _ in PLANNERS])
def test_foxglove_tool_tip_from_recorded_transforms_follows_the_trajectory(
    run_dir: Path, world: Any, planner: str
) -> None:
    r = record_of(run_dir, planner)
    msgs = list(rec.read_messages(run_dir / planner / r["recording"]))
    schemas = rec.SCHEMAS
    for _topic, schema, _, payload in msgs:  # every message valid against its (Foxglove subset) schema
        jsonschema.validate(payload, schemas[schema])
    summary = next(p for t, _, _, p in msgs if t == rec.TOPIC_SUMMARY)
    t0 = next(ns for t, _, ns, _ in msgs if t == rec.TOPIC_SUMMARY)
    # real log times: the trial starts at its wall-clock start
    assert t0 == round(dt.datetime.fromisoformat(r["started_at"]).timestamp() * 1e9)
    start = summary["playback_start"]["sec"] * 10**9 + summary["playback_start"]["nsec"]
    assert start == t0 + round(r["time_s"] * 1e9)
    # the 3D panel's robot: one frame-locked entity per link, in the link's frame
    robot = next(p for t, _, _, p in msgs if t == rec.TOPIC_ROBOT)["entities"]
    assert {e["frame_id"] for e in robot} >= {"platform", "base_link", "link1", "link2", "link6", "tool"}
    assert all(e["frame_locked"] for e in robot)

    traj, times = np.array(r["joint_trajectory"]), np.array(r["joint_trajectory_t"])
    frames: dict[str, tuple[str, np.ndarray]] = {}
    checked = []
    for topic, _, ns, payload in msgs:
        if topic != rec.TOPIC_TF:
            continue
        for tf in payload["transforms"]:
            frames[tf["child_frame_id"]] = (tf["parent_frame_id"], matrix(tf))
        if "tool" not in frames:  # the scene's static frames come first, the arm's with the first sample
            assert ns == t0
            continue
        tip = compose(frames, "tool")[:3, 3]
        if ns < start:  # planning: the arm waits at the start configuration
            assert np.linalg.norm(tip - r["ee_path"][0]) < 1e-3
            continue
        i = int(np.argmin(np.abs(times - (ns - start) / 1e9)))
        assert abs(times[i] - (ns - start) / 1e9) < 1e-6
        assert np.linalg.norm(tip - world.ee_position(traj[i])) < 1e-3  # within 1 mm
        checked.append(i)
    assert len(checked) >= 10 and checked[-1] == len(traj) - 1
    assert np.linalg.norm(tip - r["ee_path"][-1]) < 1e-3  # ends at the goal
    # joint states at the same times carry the same rows
    js = [(ns, p["position"]) for t, _, ns, p in msgs if t == rec.TOPIC_JOINTS and ns >= start]
    assert len(js) == len(checked) and np.allclose(js[-1][1], traj[-1])
