"""The ``task_free`` tier: tool-tip position plus the tool's rotation ψ about its own axis (4-D).

Agreement with ``task`` at ψ = 0, the kinematics of ψ (joint 6 alone, for this arm), conservative motion
checks (the sweep rule with the rotation included; the exact dense recheck on a few hundred random valid
motions), the compiled kernels against their numpy reference and warm-up, the config key, and every planner
that declares the tier solving a query end to end through the trial runner.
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
from towerbench.bench.config import SPACES as CONFIG_SPACES
from towerbench.bench.config import RunSpec, validate
from towerbench.bench.problems import TowerProblems
from towerbench.bench.runner import TrialRunner
from towerbench.errors import ConfigError
from towerbench.planner import available_planners, get_planner_class
from towerbench.problem import SPACES, make_problem
from towerbench.query_gen import GEN_SPACES
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.robot.task_free_compiled import PSI_BOUND, PSI_LENGTH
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


def _rot_z(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- the space
def test_spaces_are_registered_everywhere() -> None:
    assert "task_free" in SPACES and CONFIG_SPACES == SPACES and "task_free" in GEN_SPACES


def test_bounds_start_goal_and_metric(pair) -> None:
    task, free = pair
    assert free.dim == 4 and free.space == "task_free"
    np.testing.assert_array_equal(free.lower[:3], task.lower)
    np.testing.assert_array_equal(free.upper[:3], task.upper)
    assert free.lower[3] == -PSI_BOUND * PSI_LENGTH and free.upper[3] == PSI_BOUND * PSI_LENGTH
    np.testing.assert_array_equal(free.start, np.r_[task.start, 0.0])
    np.testing.assert_array_equal(free.goal, np.r_[task.goal, 0.0])
    assert free.resolution == task.resolution == free.max_sweep
    # the lever is the flange radius (link6's capsule), the largest radius joint 6 turns
    assert PSI_LENGTH == pytest.approx(0.035)
    a, b = free.start, free.start + np.array([0.0, 0.0, 0.0, 0.5 * PSI_LENGTH])  # ψ by 0.5 rad
    assert free.distance(a, b) == pytest.approx(0.5 * PSI_LENGTH)
    assert free.distance(free.start, free.goal) == pytest.approx(task.distance(task.start, task.goal))


def test_agrees_with_task_at_psi_zero(pair) -> None:
    task, free = pair
    rng = np.random.default_rng(1)
    ps = np.array([task.sample(rng) for _ in range(3000)])
    xs = np.c_[ps, np.zeros(len(ps))]
    np.testing.assert_array_equal(free.is_valid_batch(xs), task.is_valid_batch(ps))
    np.testing.assert_array_equal(free.to_joints_batch(xs), task.to_joints_batch(ps))
    np.testing.assert_array_equal(free.ee_position(xs), ps)
    valid = ps[task.is_valid_batch(ps)][:40]
    assert len(valid) >= 20
    for p in valid[:10]:
        x = np.r_[p, 0.0]
        np.testing.assert_array_equal(free.to_joints(x), task.to_joints(p))
        assert free.is_valid(x) == task.is_valid(p)
        assert free.clearance(x) == task.clearance(p)
    for p, r in zip(valid[:-1], valid[1:], strict=True):
        a, b = np.r_[p, 0.0], np.r_[r, 0.0]
        assert free.is_motion_valid(a, b) == task.is_motion_valid(p, r)
        qa, qt = free.edge_joints(a, b), task.edge_joints(p, r)
        assert (qa is None) == (qt is None)
        if qa is not None:
            np.testing.assert_array_equal(qa, qt)
    path = np.array([task.start, 0.5 * (task.start + task.goal), task.goal])
    path4 = np.c_[path, np.zeros(3)]
    assert free.dense_check(path4) == task.dense_check(path)
    ex_f, ex_t = free.executability(path4), task.executability(path)
    assert (ex_f.executable, ex_f.reason, ex_f.index) == (ex_t.executable, ex_t.reason, ex_t.index)
    assert ex_f.n_dense == ex_t.n_dense


def test_psi_is_joint_six_alone(pair) -> None:
    """For this arm ψ only turns joint 6 (the tool axis is axis 6): collisions, manipulability and the IK
    branch do not depend on it, so a task_free query is feasible exactly when its task query is."""
    _, free = pair
    rng = np.random.default_rng(2)
    xs = _valid_states(free, rng, 60)
    rot0 = free.world.base_pose[:3, :3].T @ free.query.tool_rotation
    for x in xs:
        q = free.to_joints(x)
        q0 = free.to_joints(np.r_[x[:3], 0.0])
        psi = x[3] / PSI_LENGTH
        np.testing.assert_allclose(q[:5], q0[:5], atol=0)
        assert q[5] == pytest.approx(q0[5] + psi, abs=1e-12)
        tcp = rb.fk(q)
        # the stored query rotation is orthonormal to ~1e-7 (rounded in the file): compare at 1e-6
        np.testing.assert_allclose(tcp[:3, :3], rot0 @ _rot_z(psi), atol=1e-6)
        base = free.world.base_pose
        np.testing.assert_allclose(base[:3, :3] @ tcp[:3, 3] + base[:3, 3], x[:3], atol=1e-9)
        assert free.manipulability(q) == pytest.approx(free.manipulability(q0), rel=1e-9)
        assert rb.branch_of(q) == rb.branch_of(q0)
        assert free.clearance(x) == pytest.approx(free.clearance(np.r_[x[:3], 0.0]), abs=1e-6)
    ys = np.c_[xs[:, :3], rng.uniform(free.lower[3], free.upper[3], len(xs))]
    assert free.is_valid_batch(ys).all()  # a valid position is valid at every ψ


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
    """Linear joint interpolation between the rows of a task_free edge (rotation included) moves no capsule
    point more than ``max_sweep`` from the row it left: the resolution rule with ψ in the bound."""
    _, free = pair
    pts, frames = _capsule_points()
    rng = np.random.default_rng(4)
    xs = _valid_states(free, rng, 30)
    s = np.linspace(0.0, 1.0, 9)
    worst = 0.0
    for k, a in enumerate(xs):
        d = rng.normal(size=4)
        if k % 3 == 0:
            d[:3] = 0.0  # pure rotation about the tool axis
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
        d = rng.normal(size=4)
        b = np.clip(a + rng.uniform(0.01, 0.12) * d / np.linalg.norm(d), free.lower, free.upper)
        if not free.is_motion_valid(a, b):
            continue
        n_valid += 1
        dense = free.edge_joints(a, b, free.max_sweep / 2)
        assert dense is not None and not world.in_collision_batch(dense).any()  # the exact (PyBullet) checker
    assert n_valid >= 300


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
        if not (rec["success"] and rec["geometric_success"]):
            failed[name] = (rec["status"], rec.get("execution_failure"))
            continue
        assert np.asarray(rec["joint_path"]).shape[1] == 6 and np.asarray(rec["ee_path"]).shape[1] == 3
        assert rec["cost_cm"] > 100 * 0.17  # at least the straight tool-tip distance
    assert not failed, failed
