"""Tests of the OMPL planner plugins on the numpy toy world (no PyBullet)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import towerbench.planners.ompl_bridge as bridge
import towerbench.planners.ompl_planners as op

from towerbench.errors import ConfigError
from towerbench.planner import Budget, Status, make_planner
from towerbench.testing import ToyProblem

ALL = sorted(op.OMPL_PLANNERS)
#: What a deadline may overrun by: one planner iteration plus result assembly on a loaded CI machine.
SLACK_S = 0.5


def _enclosed_goal(dim: int = 3) -> ToyProblem:
    """The goal corner cube [0.82, 1]^dim is sealed by slabs 0.02 thick (4x the check resolution)."""
    boxes = []
    for k in range(dim):
        lo, hi = np.full(dim, 0.8), np.ones(dim)
        hi[k] = 0.82
        boxes.append(np.stack([lo, hi]))
    return ToyProblem(dim, np.full(dim, 0.1), np.full(dim, 0.9), np.array(boxes))


class _RecordingToy(ToyProblem):
    """Records every motion the planner asks the problem to check."""

    def __init__(self, base: ToyProblem) -> None:
        super().__init__(base.dim, base.start, base.goal, base.boxes, resolution=base.resolution)
        self.checked: set[tuple[float, ...]] = set()

    def is_motion_valid(self, a, b) -> bool:
        self.checked.add(tuple(np.round(np.concatenate([a, b]), 12)))
        self.checked.add(tuple(np.round(np.concatenate([b, a]), 12)))
        return super().is_motion_valid(a, b)


@pytest.mark.parametrize("name", ALL)
def test_every_plugin_solves_wall3(name: str) -> None:
    problem = ToyProblem.wall(3)
    result = make_planner(name).solve(problem, Budget(time_limit=10.0, stop_at_first=True), 0)
    assert result.success and result.status is Status.EXACT, (name, result.status, result.extra)
    path = np.asarray(result.path)
    assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 3  # the wall forces a detour
    np.testing.assert_allclose(path[0], problem.start)
    np.testing.assert_allclose(path[-1], problem.goal, atol=1e-9)
    assert problem.dense_check(path) == (True, -1)
    assert result.cost == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert result.cost >= np.linalg.norm(problem.goal - problem.start) - 1e-9
    assert result.extra["ompl_planner"] == op.OMPL_PLANNERS[name].ompl_class
    assert result.collision_checks > 0 and result.motion_checks > 0
    assert 0 < result.first_solution_time_s <= result.time_s


def test_rrt_connect_solves_wall6() -> None:
    problem = ToyProblem.wall(6)
    result = make_planner("ompl_rrt_connect").solve(problem, Budget(time_limit=20.0, stop_at_first=True), 3)
    assert result.success, result.extra
    assert np.asarray(result.path).shape[1] == 6
    assert problem.dense_check(np.asarray(result.path))[0]


_SUBPROCESS = """
import json, sys
import numpy as np
from towerbench.planner import Budget, make_planner
from towerbench.testing import ToyProblem
r = make_planner("ompl_rrt_connect").solve(
    ToyProblem.wall(3), Budget(time_limit=10.0, stop_at_first=True), np.random.default_rng(int(sys.argv[1])))
print("RESULT" + json.dumps({"ok": r.success, "seeded": r.extra["ompl_seeded"],
                              "path": np.asarray(r.path).tobytes().hex()}))
"""


def _run_fresh(seed: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _SUBPROCESS, str(seed)], capture_output=True, text=True, timeout=60, check=True
    ).stdout  # nanobind's "leaked" lines go to stderr: ignored, not asserted
    line = next(x for x in out.splitlines() if x.startswith("RESULT"))
    return json.loads(line[len("RESULT") :])


def test_same_seed_fresh_process_is_bit_identical() -> None:
    a, b, c = _run_fresh(7), _run_fresh(7), _run_fresh(8)
    assert a["ok"] and b["ok"] and c["ok"]
    assert a["seeded"] and b["seeded"] and c["seeded"]
    assert a["path"] == b["path"]
    assert a["path"] != c["path"]


def test_seed_ompl_takes_effect_once_per_process() -> None:
    # in this pytest process OMPL planners have already run (or this call seeds); a second call never does
    op.seed_ompl(11)
    assert op.seed_ompl(12) is False


def test_invalid_start_returns_status_without_ompl(monkeypatch: pytest.MonkeyPatch) -> None:
    problem = ToyProblem.wall(3)
    problem.start = np.array([0.5, 0.3, 0.5])  # inside the lower slab of the wall
    planner = make_planner("ompl_rrt_connect")
    for module in (op, bridge):  # any OMPL call would raise AttributeError
        monkeypatch.setattr(module, "ob", None)
    monkeypatch.setattr(op, "og", None)
    monkeypatch.setattr(planner, "_solve", lambda *a: pytest.fail("_solve must not run"))
    result = planner.solve(problem, Budget(time_limit=1.0), 0)
    assert result.status is Status.INVALID_START and not result.success
    assert problem.n_motion_checks == 0 and problem.n_collision_checks == 1


@pytest.mark.parametrize("name", ["ompl_rrt_connect", "ompl_rrt_star", "ompl_prm", "ompl_aorrtc"])
def test_impossible_problem_is_never_success(name: str) -> None:
    problem = _enclosed_goal()
    budget = Budget(time_limit=0.3)
    result = make_planner(name).solve(problem, budget, 0)
    assert not result.success
    assert result.status in (Status.TIMEOUT, Status.APPROXIMATE)
    assert result.path is None
    # searched until the deadline (not stopped early) and stopped at it
    assert 0.95 * budget.time_limit <= result.time_s <= budget.time_limit + SLACK_S


def test_motion_checks_go_through_the_problem_at_its_resolution() -> None:
    problem = _RecordingToy(ToyProblem.wall(3))
    result = make_planner("ompl_rrt_connect").solve(problem, Budget(time_limit=10.0, stop_at_first=True), 1)
    assert result.success
    # every edge of the returned path was checked by problem.is_motion_valid (so at problem.resolution)
    path = np.asarray(result.path)
    for a, b in zip(path[:-1], path[1:], strict=True):
        assert tuple(np.round(np.concatenate([a, b]), 12)) in problem.checked
    assert result.motion_checks == problem.n_motion_checks > 0
    # and OMPL's own discretization, where used, is no coarser than the problem's
    assert result.extra["longest_valid_segment"] <= problem.resolution + 1e-12


def test_iteration_cap_stops_search() -> None:
    budget = Budget(time_limit=30.0, max_iterations=50)
    result = make_planner("ompl_rrt_star").solve(_enclosed_goal(), budget, 0)
    assert not result.success
    assert result.extra["ptc_evaluations"] == 50
    assert result.iterations <= 50 and result.time_s < budget.time_limit  # the cap, not the clock, stopped it


def test_anytime_progress_and_aorrtc_first_solution_stop() -> None:
    problem = ToyProblem.wall(3)
    seen: list[tuple[float, float]] = []
    budget = Budget(time_limit=0.5)
    full = make_planner("ompl_rrt_star").solve(problem, budget, 0, progress=lambda t, c: seen.append((t, c)))
    assert full.success and full.time_s >= 0.95 * budget.time_limit  # optimizes until the time limit
    costs = [c for _, c in full.progress]
    # at least the first solution; improvements after it depend on machine load, so only their order is tested
    assert len(costs) >= 1 and all(x > y for x, y in zip(costs[:-1], costs[1:], strict=True))
    assert seen == full.progress and costs[-1] == pytest.approx(full.cost)
    assert 0 < full.first_solution_time_s <= full.progress[-1][0] <= full.time_s
    first_budget = Budget(time_limit=5.0, stop_at_first=True)
    first = make_planner("ompl_aorrtc").solve(problem, first_budget, 0)
    # AORRTC ignores the cost threshold; our condition stops it at the first solution, long before the limit
    assert first.success and first.time_s < first_budget.time_limit / 2


def test_params_defaults_are_ompls_and_unknown_raise() -> None:
    space = op.ob.RealVectorStateSpace(3)
    bounds = op.ob.RealVectorBounds(3)
    bounds.setLow(0.0)
    bounds.setHigh(1.0)
    space.setBounds(bounds)
    si = op.ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: True)
    si.setup()
    keep = []  # planners stay alive until the end of the test
    for cls in op.OMPL_PLANNERS.values():
        if cls is op.AORRTC:  # the wheel segfaults destroying an AORRTC that never ran setup()
            assert cls.defaults == {"range": None}
            continue
        ompl_planner = getattr(op.og, cls.ompl_class)(si)
        for key, setter in cls.setters.items():
            if key == "max_nearest_neighbors":  # PRM applies its k = 10 only in setup()
                continue
            keep.append(ompl_planner)
            if key == "range":  # ours by default (None = the own planners' step), not OMPL's
                assert cls.defaults[key] is None, cls.__name__
                continue
            got = getattr(ompl_planner, "get" + setter[3:])()
            assert got == pytest.approx(cls.defaults[key]), (cls.__name__, key)
        assert set(cls.setters) == set(cls.defaults)
    with pytest.raises(ConfigError, match="unknown parameter"):
        make_planner("ompl_rrt_connect", goal_bias=0.1)
    with pytest.raises(ConfigError, match=r"planner ompl_rrt: parameter range='far' has type str"):
        make_planner("ompl_rrt", range="far")
    fast = make_planner("ompl_rrt_connect", range=0.05).solve(ToyProblem.wall(3), Budget(1.0, None, True), 0)
    assert fast.success and fast.extra["ompl_params"]["range"] == 0.05
    steps = np.linalg.norm(np.diff(np.asarray(fast.path), axis=0), axis=1)
    assert steps.max() <= 0.05 + 1e-9
    # the default range is the own planners' step: 5 % of the bounds' diagonal
    toy = ToyProblem.wall(3)
    same = make_planner("ompl_rrt_connect").solve(toy, Budget(1.0, None, True), 0)
    want = 0.05 * float(np.linalg.norm(np.asarray(toy.upper) - np.asarray(toy.lower)))
    assert same.extra["ompl_params"]["range"] == pytest.approx(want)
    assert np.linalg.norm(np.diff(np.asarray(same.path), axis=0), axis=1).max() <= want + 1e-9


def test_threaded_prm_rejects_iteration_only_budget() -> None:
    with pytest.raises(ConfigError, match="max_iterations"):
        budget = Budget(time_limit=float("inf"), max_iterations=10)
        make_planner("ompl_prm").solve(ToyProblem.wall(3), budget, 0)


@pytest.mark.parametrize("name", ["ompl_rrt_connect", "ompl_prm"])  # a Python and a C++ (threaded) condition
def test_huge_time_limit_is_not_an_immediate_timeout(name: str) -> None:
    # OMPL's timed condition overflowed beyond ~7e9 s and stopped at once (a "timeout" after 5 ms)
    result = make_planner(name).solve(ToyProblem.wall(3), Budget(time_limit=9e9, stop_at_first=True), 0)
    assert result.success and result.status is Status.EXACT, (result.status, result.extra)
    assert bridge.MAX_TIMED_S < 7e9


def test_termination_follows_the_deadline_not_a_fresh_clock() -> None:
    # a deadline that has already expired stops the search at its first poll (no OMPL timer of its own)
    planner = make_planner("ompl_rrt_star")
    budget = Budget(time_limit=0.2)
    problem = _enclosed_goal()
    result = planner._solve(problem, budget.deadline(t0=-1e6), np.random.default_rng(0), None)
    assert result.status is Status.TIMEOUT and result.path is None
    assert result.extra["ptc_evaluations"] <= 2


def test_infeasible_maps_to_no_path() -> None:
    assert bridge.STATUS_MAP[bridge.ob.PlannerStatus.INFEASIBLE] is Status.NO_PATH
