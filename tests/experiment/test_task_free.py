"""The ``task_free`` space: tool-tip position plus a tilt of the tool axis within a cone (5-D).

Agreement with ``task`` at tilt 0, the kinematics of the tilt (it moves the wrist centre and changes the
manipulability: real freedom), the unwrapping of joints 4 and 6 along edges and paths, conservative motion
checks (the sweep rule; the exact dense recheck on a few hundred random valid motions), the compiled kernels
against their numpy reference and warm-up, the config key, and every planner that declares the space solving a
query end to end through the trial runner.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.errors import ConfigError
from towerbench.experiment.config import SPACES as CONFIG_SPACES
from towerbench.experiment.config import RunSpec, validate
from towerbench.experiment.problems import TowerProblems
from towerbench.experiment.runner import TrialRunner
from towerbench.planner import available_planners, get_planner_class
from towerbench.problem import SPACES, make_problem
from towerbench.queries.generator import GEN_SPACES
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.robot.task_free_compiled import CONE_HALF_ANGLE, TILT_LENGTH, TaskFreeEdge, tilted_rotation
from towerbench.world import World

REGION = 2
#: A legacy region-2 query with a blocked straight line, non-singular endpoints (0.58 C_MAX) and 0.17 m long.
QUERY = 8


@pytest.fixture(scope="module")
def world() -> World:
    w = World(REGION)
    yield w
    w.close()


@pytest.fixture(scope="module")
def pair(world: World):
    return (make_problem(REGION, QUERY, "task", world=world), make_problem(REGION, QUERY, "task_free", world=world))


def _valid_states(problem, rng: np.random.Generator, n: int) -> np.ndarray:
    out = []
    while sum(len(o) for o in out) < n:
        xs = np.array([problem.sample(rng) for _ in range(4000)])
        out.append(xs[problem.is_valid_batch(xs)])
    return np.concatenate(out)[:n]


def _tilt0(x: np.ndarray) -> np.ndarray:
    return np.r_[x[:3], 0.0, 0.0]


# --------------------------------------------------------------------------- the space
def test_spaces_are_registered_everywhere() -> None:
    assert "task_free" in SPACES and CONFIG_SPACES == SPACES and "task_free" in GEN_SPACES


def test_bounds_start_goal_and_metric(pair) -> None:
    task, free = pair
    assert free.dim == 5 and free.space == "task_free"
    np.testing.assert_array_equal(free.lower[:3], task.lower)
    np.testing.assert_array_equal(free.upper[:3], task.upper)
    w = CONE_HALF_ANGLE * TILT_LENGTH
    np.testing.assert_array_equal(free.lower[3:], [-w, -w])
    np.testing.assert_array_equal(free.upper[3:], [w, w])
    np.testing.assert_array_equal(free.start, np.r_[task.start, 0.0, 0.0])
    np.testing.assert_array_equal(free.goal, np.r_[task.goal, 0.0, 0.0])
    assert free.resolution == task.resolution == free.max_sweep
    # the lever is the tool tip to wrist centre distance; the cone is 20 degrees
    assert TILT_LENGTH == pytest.approx(rb.MDH_D[5] + rb.TOOL_LENGTH) and CONE_HALF_ANGLE == pytest.approx(np.pi / 9)
    a, b = free.start, free.start + np.array([0.0, 0.0, 0.0, 0.1 * TILT_LENGTH, 0.0])  # a tilt by 0.1 rad
    assert free.distance(a, b) == pytest.approx(0.1 * TILT_LENGTH)
    assert free.distance(free.start, free.goal) == pytest.approx(task.distance(task.start, task.goal))
    # the box corners are outside the round cone: invalid, never sampled, no motion to them
    corner = np.r_[free.start[:3], 0.9 * w, 0.9 * w]
    assert not free.is_valid(corner) and not free.is_motion_valid(free.start, corner)
    assert free.is_valid_batch(np.array([np.r_[free.start[:3], 0.99 * w, 0.0]]))[0]
    rng = np.random.default_rng(0)
    xs = np.array([free.sample(rng) for _ in range(2000)])
    tilt = np.hypot(xs[:, 3], xs[:, 4]) / TILT_LENGTH
    assert tilt.max() <= CONE_HALF_ANGLE and tilt.max() > 0.98 * CONE_HALF_ANGLE


def test_agrees_with_task_at_tilt_zero(pair) -> None:
    task, free = pair
    rng = np.random.default_rng(1)
    ps = np.array([task.sample(rng) for _ in range(3000)])
    xs = np.c_[ps, np.zeros((len(ps), 2))]
    np.testing.assert_array_equal(free.is_valid_batch(xs), task.is_valid_batch(ps))
    np.testing.assert_array_equal(free.to_joints_batch(xs), task.to_joints_batch(ps))
    np.testing.assert_array_equal(free.ee_position(xs), ps)
    valid = ps[task.is_valid_batch(ps)][:40]
    assert len(valid) >= 20
    for p in valid[:10]:
        x = np.r_[p, 0.0, 0.0]
        np.testing.assert_array_equal(free.to_joints(x), task.to_joints(p))
        assert free.is_valid(x) == task.is_valid(p)
        assert free.clearance(x) == task.clearance(p)
    for p, r in zip(valid[:-1], valid[1:], strict=True):
        a, b = np.r_[p, 0.0, 0.0], np.r_[r, 0.0, 0.0]
        assert free.is_motion_valid(a, b) == task.is_motion_valid(p, r)
        qa, qt = free.edge_joints(a, b), task.edge_joints(p, r)
        assert (qa is None) == (qt is None)
        if qa is not None:
            np.testing.assert_array_equal(qa, qt)
    path = np.array([task.start, 0.5 * (task.start + task.goal), task.goal])
    path5 = np.c_[path, np.zeros((3, 2))]
    assert free.dense_check(path5) == task.dense_check(path)
    np.testing.assert_array_equal(free.path_joints(path5), task.path_joints(path))
    ex_f, ex_t = free.executability(path5), task.executability(path)
    assert (ex_f.executable, ex_f.reason, ex_f.index) == (ex_t.executable, ex_t.reason, ex_t.index)
    assert ex_f.n_dense == ex_t.n_dense


def test_the_tilt_is_real_freedom(pair) -> None:
    """The tilt rotates the tool about its tip within the cone (rotation about the tool axis fixed), moves the
    wrist centre by 2 L sin(θ/2) and changes joints 1-5 and the manipulability, unlike a rotation about the
    tool axis (joint 6 alone for this arm); near θ5 = 0 a tilt takes the arm away from the wrist singularity."""
    _, free = pair
    rng = np.random.default_rng(2)
    xs = _valid_states(free, rng, 60)
    rot0 = free.world.base_pose[:3, :3].T @ free.query.tool_rotation
    base = free.world.base_pose
    ratios = []
    for x in xs:
        q, q0 = free.to_joints(x), free.to_joints(_tilt0(x))
        a, b = x[3:] / TILT_LENGTH
        theta = np.hypot(a, b)
        tcp = rb.fk(q)
        # the stored query rotation is orthonormal to ~1e-7 (rounded in the file): compare at 1e-6
        np.testing.assert_allclose(tcp[:3, :3], tilted_rotation(rot0, a, b), atol=1e-6)
        np.testing.assert_allclose(base[:3, :3] @ tcp[:3, 3] + base[:3, 3], x[:3], atol=1e-9)
        assert np.arccos(np.clip(tcp[:3, 2] @ rot0[:, 2], -1, 1)) == pytest.approx(theta, abs=1e-5)
        if q0 is None:
            continue
        wrist, wrist0 = rb.fk_frames(q)[5][:3, 3], rb.fk_frames(q0)[5][:3, 3]  # the wrist centre (frame 5 origin)
        assert np.linalg.norm(wrist - wrist0) == pytest.approx(2 * TILT_LENGTH * np.sin(theta / 2), abs=1e-5)
        if theta > 0.05:
            assert np.abs(q[:5] - q0[:5]).max() > 1e-3
            ratios.append(free.manipulability(q) / free.manipulability(q0))
    assert len(ratios) >= 30 and max(ratios) > 1.2 and min(ratios) < 1 / 1.2
    # a configuration 2 degrees from the wrist singularity: tilting within the cone raises the manipulability
    q_near = rb.HOME_Q.copy()
    q_near[4] = np.radians(-2.0)
    tcp = rb.fk(q_near)
    edge = TaskFreeEdge(tcp[:3, :3], np.eye(4), int(rb.branch_of(q_near)), free._radii)
    np.testing.assert_allclose(edge.ik(np.r_[tcp[:3, 3], 0.0, 0.0]), q_near, atol=1e-9)
    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    tilts = 0.9 * CONE_HALF_ANGLE * TILT_LENGTH * np.c_[np.cos(ang), np.sin(ang)]
    qs = edge.ik_batch(np.c_[np.broadcast_to(tcp[:3, 3], (16, 3)), tilts])
    gain = np.nanmax(free.manipulability_batch(qs)) / free.manipulability(q_near)
    assert gain > 5.0, gain


def test_edges_unwrap_joints_four_and_six_and_paths_stay_continuous(pair) -> None:
    """Joint 6 passing ±π along an edge is continuous (unwrapped beyond π, inside its ±2π limits), although the
    single-state IK wraps; a path through such an edge continues from the unwrapped configuration."""
    _, free = pair
    rng = np.random.default_rng(6)
    xs = _valid_states(free, rng, 400)
    qs = free.to_joints_batch(xs)
    n_cross = 0
    for x, q in zip(xs, qs, strict=True):
        if abs(q[5]) < np.pi - 0.4 or n_cross >= 3:
            continue
        d = rng.normal(size=2)
        b = x.copy()
        b[3:] = 0.95 * CONE_HALF_ANGLE * TILT_LENGTH * d / np.linalg.norm(d)
        e = free.edge_joints(x, b)
        if e is None or not (np.abs(e[:, 5]) > np.pi).any():
            continue
        n_cross += 1
        qb = free.to_joints(b)
        assert abs(abs(e[-1, 5] - qb[5]) - 2 * np.pi) < 1e-9  # the wrapped IK of the end is 2π away
        np.testing.assert_allclose(e[-1, :5], qb[:5], atol=1e-9)
        assert np.abs(np.diff(e, axis=0)).max() < 0.1  # no jump
        np.testing.assert_allclose(free.edge_joints_reference(x, b), e, atol=1e-12)
        # a path x -> b -> x: the dense joints continue through b and come back to the start
        dense = free.path_joints(np.array([x, b, x]))
        assert np.abs(np.diff(dense, axis=0)).max() < 0.1
        np.testing.assert_allclose(dense[-1], dense[0], atol=1e-9)
    assert n_cross >= 1


def test_compiled_edges_match_the_numpy_reference(pair) -> None:
    _, free = pair
    rng = np.random.default_rng(3)
    xs = _valid_states(free, rng, 41)
    n_ok = 0
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        b = a + 0.1 * (b - a) / np.linalg.norm(b - a) * rng.uniform(0.2, 1.0)
        b = np.clip(b, free.lower, free.upper)
        fast, ref = free.edge_joints(a, b), free.edge_joints_reference(a, b)
        assert (fast is None) == (ref is None)
        if fast is not None:
            n_ok += 1
            np.testing.assert_allclose(fast, ref, atol=1e-12)
    assert n_ok >= 20


def _capsule_points() -> tuple[np.ndarray, np.ndarray]:
    """Surface points of the arm's capsules (ends ± radius along the frame axes) and their frames."""
    p0, p1, rad, frame, _ = ARM_CAPSULES
    pts, frames = [], []
    offsets = np.vstack([np.zeros(3), np.eye(3), -np.eye(3)])
    for a, b, r, f in zip(p0, p1, rad, frame, strict=True):
        for e in (a, b, 0.5 * (a + b)):
            for o in offsets:
                pts.append(e + r * o)
                frames.append(f)
    return np.array(pts), np.array(frames)


def test_checked_steps_move_no_arm_point_more_than_max_sweep(pair) -> None:
    """Linear joint interpolation between the rows of a task_free edge (tilt included) moves no capsule
    point more than ``max_sweep`` from the row it left: the resolution rule with the tilt in the bound."""
    _, free = pair
    pts, frames = _capsule_points()
    rng = np.random.default_rng(4)
    xs = _valid_states(free, rng, 30)
    s = np.linspace(0.0, 1.0, 9)
    worst = 0.0
    for k, a in enumerate(xs):
        d = rng.normal(size=5)
        if k % 3 == 0:
            d[:3] = 0.0  # a pure tilt of the tool axis
        b = np.clip(a + 0.08 * d / np.linalg.norm(d), free.lower, free.upper)
        qs = free.edge_joints(a, b)
        if qs is None:
            continue
        qi = qs[:-1, None, :] + s[None, :, None] * np.diff(qs, axis=0)[:, None, :]  # (steps, 9, 6)
        fr = rb.fk_frames(qi)[..., frames, :, :]  # (steps, 9, points, 4, 4)
        pos = np.einsum("...ij,...j->...i", fr[..., :3, :3], pts) + fr[..., :3, 3]
        worst = max(worst, float(np.linalg.norm(pos - pos[:, :1], axis=-1).max()))
    assert 0.5 * free.max_sweep < worst <= free.max_sweep


def test_fast_motion_checks_are_conservative_under_the_exact_dense_recheck(pair, world: World) -> None:
    _, free = pair
    rng = np.random.default_rng(5)
    xs = _valid_states(free, rng, 450)
    n_valid = 0
    for a in xs:
        d = rng.normal(size=5)
        b = np.clip(a + rng.uniform(0.01, 0.12) * d / np.linalg.norm(d), free.lower, free.upper)
        if not free.is_motion_valid(a, b):
            continue
        n_valid += 1
        dense = free.edge_joints(a, b, free.max_sweep / 2)
        assert dense is not None and not world.in_collision_batch(dense).any()  # the exact (PyBullet) checker
    assert n_valid >= 200


def test_no_kernel_compiles_after_warm_up_in_a_fresh_process() -> None:
    code = f"""
import json
import numpy as np
from towerbench import kernels
kernels.warm_up()
before = {{k: len(d.signatures) for k, d in kernels.dispatchers().items()}}
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem
p = make_problem({REGION}, {QUERY}, "task_free")
r = make_planner("bbirrt").solve(p, Budget(time_limit=5.0, stop_at_first=True), 0)
p.executability(np.asarray(r.path))
p.is_valid_batch(np.array([p.start, p.goal]))
after = {{k: len(d.signatures) for k, d in kernels.dispatchers().items()}}
new = {{k: after[k] - before[k] for k in after if after[k] != before[k]}}
free = sorted(k for k in before if "task_free" in k)
print(json.dumps({{"success": bool(r.success), "new": new, "free_kernels": free}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["success"]
    assert res["new"] == {}, f"kernels compiled after warm_up(): {res['new']}"
    assert len(res["free_kernels"]) >= 4  # the task_free kernels are among the dispatchers scanned


# --------------------------------------------------------------------------- config and planners
def test_config_accepts_task_free_and_refuses_an_unknown_space_in_one_line(tmp_path: Path) -> None:
    base = {"planner": {"name": "bbirrt"}, "region": REGION}
    assert validate({**base, "space": "task_free"}).space == "task_free"
    with pytest.raises(ConfigError, match="space must be one of task, joint, task_free"):
        validate({**base, "space": "task-free"})
    with pytest.raises(ConfigError, match="does not support space 'task_free'"):
        validate({**base, "planner": {"name": "a_star"}, "space": "task_free"})
    exe = shutil.which("towerbench", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    assert exe is not None
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    proc = subprocess.run(
        [exe, "run", "space=taskfree", f"hydra.run.dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tmp_path,
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and "leaked" not in ln]
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert len(lines) == 1 and lines[0].startswith("towerbench: error:") and "task_free" in lines[0], proc.stderr


def test_planner_spaces() -> None:
    free = {n for n in available_planners() if "task_free" in get_planner_class(n).spaces}
    expected = {
        "bbirrt",
        "bas_rrt_star_connect",
        "rrt_star_connect",
        "informed_rrt_star",
        "ompl_rrt_connect",
        "ompl_prm_star",
        "ompl_bit_star",
    }
    assert expected <= free
    assert {n for n in available_planners() if n.startswith("ompl_")} <= free
    assert {"a_star", "learned"}.isdisjoint(free)


class _SharedWorldSource(TowerProblems):
    """The real tower problems over one world shared by every planner's job (closed by the fixture)."""

    def __init__(self, spec: RunSpec, world: World) -> None:
        super().__init__(spec.region, spec.space, spec.margin)
        self._world = world

    def close(self) -> None:
        pass


def test_every_task_free_planner_solves_a_query_through_the_runner(tmp_path: Path, world: World) -> None:
    names = [n for n in available_planners() if "task_free" in get_planner_class(n).spaces]
    failed = {}
    for name in names:
        spec = RunSpec(
            planner=name,
            planner_params={},
            region=REGION,
            space="task_free",
            time_limit=30.0,
            stop_at_first=True,
            max_iterations=None,
            runs=1,
            seed=0,
            queries=(QUERY,),
            margin=0.005,
            query_file=None,
            record=False,
            progress=False,
        )
        (rec,) = TrialRunner(spec, tmp_path / name, problem_factory=lambda s: _SharedWorldSource(s, world)).run()
        assert rec["space"] == "task_free" and rec["planner"] == name
        if not (rec["executable"] and rec["geometric_success"]):
            failed[name] = (rec["status"], rec.get("execution_failure"))
            continue
        assert np.asarray(rec["joint_path"]).shape[1] == 6 and np.asarray(rec["ee_path"]).shape[1] == 3
        assert rec["cost_cm"] > 100 * 0.17  # at least the straight tool-tip distance
    assert not failed, failed
