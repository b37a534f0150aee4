"""Digital twin: scan, PL-ICP registration (§3.1) and simulated execution (§4.2)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.execution import ExecutionParams, execute_path, time_parameterize
from towerbench.problem import make_problem
from towerbench.queries.named import load_named_queries
from towerbench.queries.named_search import build_named_queries
from towerbench.twin.as_built import make_as_built
from towerbench.twin.cli import execute_main, simulate_registration, write_corrected_scene
from towerbench.twin.icp import point_to_plane_rmse
from towerbench.twin.model_cloud import surface_distance
from towerbench.twin.scan import TowerScanner, default_viewpoints


@pytest.fixture(scope="module")
def report1(world1):
    return simulate_registration(1, seed=0, world=world1)


def test_rmse_is_point_to_plane_as_in_section_3_1():
    rng = np.random.default_rng(0)
    src = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), np.zeros(50)])
    resid = rng.normal(0, 0.002, 50)
    dst = src.copy()
    dst[:, 2] -= resid  # n_iᵀ(P_i − P_ji) = resid_i with n = +z
    dst[:, :2] += rng.uniform(-0.01, 0.01, (50, 2))  # tangential offsets do not count
    normals = np.tile([0.0, 0.0, 1.0], (50, 1))
    assert point_to_plane_rmse(np.eye(4), src, dst, normals) == pytest.approx(np.sqrt(np.mean(resid**2)))
    t = np.eye(4)
    t[2, 3] = 0.003
    assert point_to_plane_rmse(t, src, dst, normals) == pytest.approx(np.sqrt(np.mean((resid + 0.003) ** 2)))


def test_scan_points_lie_on_the_as_built_surfaces(world1):
    rng = np.random.default_rng(3)
    ab = make_as_built(world1.primitives, world1.mount_pose, rng)
    vp = default_viewpoints(world1.base_pose, world1.mount_pose, 2)
    with TowerScanner(ab.primitives) as scanner:
        scan = scanner.scan(vp, ab.offset @ world1.base_pose, world1.base_pose, rng)
    world_pts = scan.clean @ ab.offset[:3, :3].T + ab.offset[:3, 3]
    d = surface_distance(ab.primitives, world_pts[::10])
    assert np.median(d) < 1e-5  # depth buffer → metric depth → back-projection is exact
    # bolts too: they are rendered as 256-gon meshes (PyBullet's <cylinder> put them ~1 mm off)
    assert np.percentile(d, 99.9) < 1e-5
    noise = np.linalg.norm(scan.points - scan.clean, axis=1)[~scan.outlier]
    assert 0.0006 < np.median(noise) < 0.0009  # |N(0, 1 mm)| median = 0.67 mm
    assert 0.02 < scan.outlier.mean() < 0.04


@pytest.mark.parametrize("region", [1, 2, 3])
def test_registration_recovers_the_robot_pose_offset(region, world1, report1):
    rep = report1 if region == 1 else simulate_registration(region, seed=0, refine=False)
    assert rep.truth["t_err"] < 0.002
    assert math.degrees(rep.truth["r_err"]) < 0.2
    assert rep.result.rmse_before > 0.005
    assert rep.result.rmse_after < 0.0015


def test_refinement_reaches_the_paper_accuracy_on_clean_points(report1):
    r = report1.result
    assert r.rmse_refined < r.rmse_after
    assert report1.truth["clean_rmse_refined"] < 0.00062
    assert report1.truth["clean_rmse_refined"] < report1.truth["clean_rmse_rigid"]


def test_corrected_scene_loads(report1, tmp_path):
    from towerbench.export import load_scene

    path = write_corrected_scene(report1, tmp_path)
    world, _ = load_scene(path)
    try:
        assert np.allclose(world.mount_pose, report1.corrected_mount)
        assert np.allclose(world.base_pose, report1.corrected_base, atol=1e-6)
    finally:
        world.close()


def test_named_queries_are_stored_and_reproducible(world1):
    stored = load_named_queries()
    built = {q.name: q for q in build_named_queries(world1)}
    assert set(stored) == {"test_a", "test_b"}
    for name, q in stored.items():
        assert np.allclose(q.start_joints, built[name].start_joints)
        assert np.allclose(q.goal_joints, built[name].goal_joints)
        assert q.straight_line_free == built[name].straight_line_free
        assert q.difficulty == built[name].difficulty


def test_time_parameterization_respects_limits():
    q = np.linspace(rb.HOME_Q, rb.HOME_Q + np.array([0.8, -0.4, 0.5, 1.0, 0.3, -1.0]), 200)
    tr = time_parameterize(q)
    assert np.allclose(tr.q[0], q[0], atol=1e-6) and np.allclose(tr.q[-1], q[-1], atol=1e-6)
    assert np.all(np.abs(tr.qd) <= rb.VELOCITY_LIMITS * 1.01)
    assert np.all(np.abs(tr.qdd) <= rb.ACCEL_LIMITS * 1.0001)
    # joint 4 moves 1 rad at <= 3 rad/s and <= 10 rad/s²: bang-bang bound 2·sqrt(1/10) s
    assert 2 * math.sqrt(1.0 / 10.0) <= tr.duration < 3.0


def test_execution_detects_contact_with_the_leg(world1):
    q = load_named_queries()["test_b"]
    problem = make_problem(1, q, "task", world=world1)
    # straight from the start towards the goal, into the leg splice (IK is continuous over the first 40 %)
    joints = problem.edge_joints(problem.start, problem.start + 0.4 * (problem.goal - problem.start))
    assert joints is not None and world1.in_collision_batch(joints).any()
    res = execute_path(world1, joints)
    assert not res.success and res.reason == "contact"
    # the leg, its splice's cover plates or the splice bolts
    assert res.contact is not None and res.contact[1].startswith(("leg0", "cover_l0", "bolt"))
    assert not world1.in_collision(problem.to_joints(problem.start))  # the world is restored


def test_execution_flags_the_wrist_singularity(world1):
    a = rb.HOME_Q.copy()
    a[4] = -0.4
    b = a.copy()
    b[4] = 0.4  # θ5 = 0 on the way: axes 4 and 6 aligned
    joints = np.linspace(a, b, 101)  # the middle row has θ5 = 0 exactly
    assert not world1.in_collision_batch(joints).any()
    res = execute_path(world1, joints)
    assert res.reason == "singular"
    assert res.min_manipulability < ExecutionParams().singular_fraction * rb.C_MAX
    assert np.min(res.path_manipulability) < 1e-6


def _probe_planner(draws: list[float], crash: bool = False) -> Any:
    """``make_planner`` stand-in: records its stream's first draw and finds nothing (or crashes)."""
    from towerbench.planner import Planner, PlanResult, Status

    class Probe(Planner):
        name = "probe"

        def _solve(self, problem: Any, deadline: Any, rng: np.random.Generator, progress: Any) -> PlanResult:
            draws.append(float(rng.random()))
            if crash:
                raise ValueError("probe crashed")
            return PlanResult(False, Status.TIMEOUT)

    return lambda name, **params: Probe()


@pytest.mark.parametrize(("query", "index"), [("test_b", 1), ("3", 3)])
def test_execute_plans_the_trial_towerbench_run_would(query: str, index: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """``towerbench execute`` plans run 0 of the query as ``towerbench run`` numbers it; a failure says why."""
    from towerbench.errors import ConfigError
    from towerbench.experiment.trial import trial_seed

    draws: list[float] = []
    monkeypatch.setattr("towerbench.planner.make_planner", _probe_planner(draws))
    with pytest.raises(ConfigError, match=r"^planning failed: timeout after \d+\.\d\d s$"):
        execute_main([f"query={query}", "planner=probe", "seed=3"])
    assert draws == [trial_seed(3, 1, index, 0)[1].random()]


def test_execute_reports_a_crashing_planner(monkeypatch: pytest.MonkeyPatch) -> None:
    from towerbench.errors import ConfigError

    monkeypatch.setattr("towerbench.planner.make_planner", _probe_planner([], crash=True))
    with pytest.raises(ConfigError, match=r"planning failed: crash after .* s \(ValueError: probe crashed\)"):
        execute_main(["query=test_a", "planner=probe"])


def test_execute_runs_a_planned_path(capsys: pytest.CaptureFixture[str]) -> None:
    assert execute_main(["query=test_a", "planner=rrt_star_connect", "time=5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("planned in ") and "execution: ok" in out
