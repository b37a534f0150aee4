"""The paper's Tests A and B as named queries: well-posed, computed labels, Test B separates, both execution modes."""

from __future__ import annotations

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.execution import (
    EXECUTION_MODES,
    execute_path,
    execute_waypoints,
    execution_modes,
    interpolate_waypoints,
    waypoint_trajectory,
)
from towerbench.problem import MANIPULABILITY_THRESHOLD, PlanningProblem
from towerbench.queries.named import NAMED_SPACE, load_named_queries
from towerbench.queries.named_search import (
    LEG_MEMBERS,
    ManipulabilityAwareProblem,
    blocking_members,
    path_minima,
    route_profile,
    separates,
    shortest_route,
    singular_factors,
)
from towerbench.queries.screening import endpoint_rejection

REASONS = {"ok", "contact", "singular", "tracking", "goal_not_reached"}


@pytest.fixture(scope="module")
def named():
    return load_named_queries()


def _problem(world, q, collision="fast"):
    return PlanningProblem(world, q, q.difficulty["space"], collision=collision)


@pytest.mark.parametrize("name", ["test_a", "test_b"])
def test_endpoints_pass_the_screening_floors(world1, named, name):
    q = named[name]
    assert q.difficulty["space"] == NAMED_SPACE
    assert endpoint_rejection(_problem(world1, q), _problem(world1, q, "exact")) is None


@pytest.mark.parametrize("name", ["test_a", "test_b"])
def test_straight_line_free_is_the_motion_check(world1, named, name):
    q = named[name]
    p = _problem(world1, q)
    assert q.straight_line_free == bool(p.is_motion_valid(p.start, p.goal))
    assert q.difficulty["straight_line_free"] == q.straight_line_free


def test_test_a_is_straight_and_test_b_crosses_the_leg(world1, named):
    assert named["test_a"].straight_line_free
    assert not named["test_b"].straight_line_free
    assert blocking_members(_problem(world1, named["test_b"], "exact")) & LEG_MEMBERS


def test_manipulability_factors_exactly():
    q = np.random.default_rng(0).uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, (20, 6))
    rho, s_elbow, s_wrist = singular_factors(q).T
    assert np.allclose(rb.MDH_A[2] * rb.MDH_D[3] * rho * s_elbow * s_wrist, rb.manipulability(q), rtol=1e-9)


@pytest.fixture(scope="module")
def test_b_routes(world1, named):
    """Test B's shortest route (A* 1 cm + greedy shortcut) and the manipulability-aware one."""
    p = _problem(world1, named["test_b"])
    return p, shortest_route(p), shortest_route(ManipulabilityAwareProblem(p))


def test_test_b_shortest_route_dips_where_an_executable_route_exists(named, test_b_routes):
    p, route, aware = test_b_routes
    assert route is not None and aware is not None
    prof = route_profile(p, route)
    assert prof.min_fraction < MANIPULABILITY_THRESHOLD and not prof.executable
    assert prof.limiting_factor == named["test_b"].difficulty["shortest_route_limiting_factor"] == "wrist"
    assert abs(prof.argmin_joints[4]) < 0.05  # θ5 ≈ 0: joint 4's and joint 6's axes aligned
    verdict = p.executability(aware)
    assert verdict.executable and verdict.min_manipulability >= MANIPULABILITY_THRESHOLD * rb.C_MAX


def test_test_b_routes_execute_as_their_profiles_say(world1, test_b_routes):
    """Dense tracking stops the shortest route at the singularity and runs the manipulability-aware one."""
    p, route, aware = test_b_routes
    assert execute_path(world1, p.path_joints(route)).reason == "singular"
    ex = execute_path(world1, p.path_joints(aware))
    assert ex.success, ex.reason
    assert ex.min_manipulability >= MANIPULABILITY_THRESHOLD * rb.C_MAX and ex.final_error < 1e-3


def test_test_b_separates_on_a_small_run(world1, named):
    """RRT*-Connect and BAS-RRT*-Connect (deterministic by trial seed), five runs: in most, a path dips below 0.05."""
    baselines = ["rrt_star_connect", "bas_rrt_star_connect"]
    minima = path_minima(world1, named["test_b"], baselines, range(5), time_limit=5.0)
    assert sum(separates(minima, baselines)) >= 4, minima


def test_waypoint_trajectory_is_joint_linear_within_limits():
    wp = np.array([rb.HOME_Q, rb.HOME_Q + [0.8, -0.4, 0.5, 1.0, 0.3, -1.0], rb.HOME_Q + [0.2, 0.1, 0.0, 0.0, 0.0, 0.0]])
    tr = waypoint_trajectory(wp)
    assert np.all(np.abs(tr.qd) <= rb.VELOCITY_LIMITS * (1 + 1e-9))
    assert np.all(np.abs(tr.qdd) <= rb.ACCEL_LIMITS * (1 + 1e-9))
    assert np.allclose(tr.q[[0, -1]], wp[[0, -1]])
    for w in wp:  # passes through every waypoint, at rest
        k = int(np.argmin(np.abs(tr.q - w).max(axis=1)))
        assert np.abs(tr.q[k] - w).max() < 1e-9 and np.abs(tr.qd[k]).max() < 0.05
    # every sample lies on the chord of its segment
    first = tr.q[tr.t <= tr.t[np.argmin(np.abs(tr.q - wp[1]).max(axis=1))]]
    u = (first - wp[0]) @ (wp[1] - wp[0]) / np.sum((wp[1] - wp[0]) ** 2)
    assert np.allclose(first, wp[0] + u[:, None] * (wp[1] - wp[0]), atol=1e-9)
    dense = interpolate_waypoints(wp)
    assert np.allclose(dense[[0, -1]], wp[[0, -1]]) and len(dense) > 100


def test_waypoint_mode_flags_a_chord_through_the_wrist_singularity(world1):
    a = rb.HOME_Q.copy()
    a[4] = -0.4
    b = a.copy()
    b[4] = 0.4  # the chord passes θ5 = 0
    res = execute_waypoints(world1, np.array([a, b]))
    assert res.reason == "singular" and not res.success


def test_both_execution_modes_run_on_a_planned_path(world1, named):
    from towerbench.planner import Budget, make_planner

    p = _problem(world1, named["test_a"])
    res = make_planner("rrt_star_connect").solve(p, Budget(time_limit=5.0), 0)
    assert res.success
    rec = execution_modes(world1, p, res.path)
    assert EXECUTION_MODES == ("dense", "waypoints")
    for suffix in ("", "_waypoints"):
        assert rec[f"execution_reason{suffix}"] in REASONS
        assert isinstance(rec[f"executed{suffix}"], bool)
        assert rec[f"executed{suffix}"] == (rec[f"execution_reason{suffix}"] == "ok")
    assert rec["execution_duration_waypoints_s"] > 0
    assert len(rec["joint_trajectory_t"]) == len(p.path_joints(res.path))


def test_the_named_table_shows_both_execution_modes():
    from towerbench.report.pages import render_named_table
    from towerbench.report.tables import waypoint_execution_summary

    trials = [
        {"execute": True, "executed": False, "executed_waypoints": True, "execution_reason_waypoints": "ok"},
        {"execute": True, "executed": False, "executed_waypoints": False, "execution_reason_waypoints": "contact"},
        {"execute": True, "executed": None, "executed_waypoints": None, "execution_reason_waypoints": None},
        {"execute": True, "executed": True},  # recorded before the waypoint mode: not counted
    ]
    s = waypoint_execution_summary(trials)
    assert s["execution_waypoints_trials"] == 3
    assert s["execution_waypoints_pct"] == pytest.approx(100 / 3)
    assert s["execution_reasons_waypoints"] == {"contact": 1, "ok": 1}
    assert np.isnan(waypoint_execution_summary(trials[3:])["execution_waypoints_pct"])
    row = {
        "query_name": "test_b",
        "algorithm": "BBI-RRT* Connect",
        "trials": 3,
        "time_mean_s": 0.1,
        "cost_mean_cm": 30.0,
        "success_pct": 0.0,
        "execution_pct": 0.0,
        "execution_reasons": {"singular": 2},
        "paper_t6": None,
        "label": "bbirrt",
        **s,
    }
    table = render_named_table([row])
    assert "Execution success, waypoints (%)" in table[2]
    assert "| 0 | singular 2 | 33 | contact 1, ok 1 |" in table[4]


def test_path_minima_runs_the_named_sweeps_trials(world1, named):
    """With the named file's query numbers, path_minima's trials are the committed named sweep's (same seeds)."""
    import json
    from pathlib import Path

    results = Path(__file__).resolve().parents[2] / "leaderboard/results/named/2_rrt_star_connect_region1"
    recs = [json.loads(line) for line in (results / "results.jsonl").read_text().splitlines()]
    by_run = {r["run"]: r for r in recs if r["query_name"] == "test_b"}
    assert by_run[0]["seed"] == 0 and by_run[0]["query"] == list(named).index("test_b") == 1
    minima = path_minima(world1, named["test_b"], ["rrt_star_connect"], [0, 1], time_limit=2.0, query_index=1)
    expected = [by_run[k]["min_dense_manipulability"] / rb.C_MAX for k in (0, 1)]
    assert minima["rrt_star_connect"] == pytest.approx(expected, rel=1e-9)
