"""End-to-end tests of towerbench's own planners on the numpy toy problems."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from towerbench.planners.common.tree import Tree

from towerbench.planner import Budget, PlanResult, Status, get_planner_class, make_planner
from towerbench.testing import ToyProblem

OWN = ["bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "informed_rrt_star", "a_star"]
SAMPLING = ["bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "informed_rrt_star"]
WALL_OPT_3D = 2 * math.hypot(0.35, 0.15) + 0.1  # through the hole's lower edge (y = 0.65)
#: What a deadline may overrun by: one planner iteration plus result assembly on a loaded CI machine.
SLACK_S = 0.5


def _planner(name: str, **params: object):
    """The planner without its iteration caps (these tests stop on the budget instead)."""
    for cap in ("iter_max", "refine_iterations"):
        if cap in get_planner_class(name).defaults:
            params.setdefault(cap, None)
    return make_planner(name, **params)


def _two_fresh_processes(code: str) -> list[str]:
    """Standard output of ``python -c code`` in two fresh interpreters."""
    return [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        for _ in range(2)
    ]


def _enclosed_goal(dim: int = 3) -> ToyProblem:
    """No path: the goal corner cube [0.82, 1]^dim is sealed by slabs 0.02 thick (4x the check resolution)."""
    boxes = []
    for k in range(dim):
        lo, hi = np.full(dim, 0.8), np.ones(dim)
        hi[k] = 0.82
        boxes.append(np.stack([lo, hi]))
    return ToyProblem(dim, np.full(dim, 0.1), np.full(dim, 0.9), np.array(boxes))


def _enclosed_start(dim: int = 3, gap: float = 0.01, wall: float = 0.2) -> ToyProblem:
    """The start sits in a free cube of half-side ``gap`` inside a shell ``wall`` thick (thicker than the
    default step, 5 % of the diagonal): every move from the start ends inside the shell."""
    c = np.full(dim, 0.3)
    boxes = []
    for k in range(dim):
        for side in (-1, 1):
            lo, hi = c - gap - wall, c + gap + wall
            if side < 0:
                hi[k] = c[k] - gap
            else:
                lo[k] = c[k] + gap
            boxes.append(np.stack([lo, hi]))
    return ToyProblem(dim, c, np.full(dim, 0.9), np.array(boxes))


def _assert_costs_consistent(tree: Tree) -> None:
    """Every node's cost-to-come is its parent's plus the edge length; depths and child lists agree."""
    n = tree.n
    par = tree.parent[1:n]
    assert tree.parent[0] == -1 and tree.cost[0] == 0.0 and np.all((par >= 0) & (par < n))
    edge = np.linalg.norm(tree.x[1:n] - tree.x[par], axis=1)
    np.testing.assert_allclose(tree.cost[1:n], tree.cost[par] + edge, rtol=0.0, atol=1e-9)
    np.testing.assert_array_equal(tree.depth[1:n], tree.depth[par] + 1)
    assert sorted(c for kids in tree.children for c in kids) == list(range(1, n))
    assert all(tree.parent[c] == i for i, kids in enumerate(tree.children) for c in kids)


def _assert_valid_solution(res: PlanResult, prob: ToyProblem) -> None:
    assert res.success and res.status is Status.EXACT
    path = np.asarray(res.path)
    assert np.array_equal(path[0], prob.start) and np.array_equal(path[-1], prob.goal)
    assert prob.dense_check(path) == (True, -1)
    assert res.cost == pytest.approx(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))
    assert res.cost >= np.linalg.norm(prob.goal - prob.start) - 1e-9


@pytest.mark.parametrize("name", OWN)
def test_registered_under_their_names(name: str) -> None:
    # their configs are the classes' defaults: test_hydra.py::test_planner_configs_come_from_the_classes
    assert get_planner_class(name).name == name


@pytest.mark.parametrize("name", OWN)
def test_solves_wall_3d(name: str) -> None:
    prob = ToyProblem.wall(3)
    checks0 = prob.n_collision_checks, prob.n_motion_checks
    res = _planner(name).solve(prob, Budget(time_limit=20.0, stop_at_first=True), 0)
    # Planner.solve counts the whole call (start/goal, search, dense re-check): the problem's counters moved as much
    assert res.collision_checks == prob.n_collision_checks - checks0[0] > 0
    assert res.motion_checks == prob.n_motion_checks - checks0[1] > 0
    _assert_valid_solution(res, prob)
    assert res.first_solution_time_s is not None
    assert res.iterations > 0 and sum(res.tree_sizes) > 1


@pytest.mark.parametrize("name", ["bbirrt", "informed_rrt_star", "rrt_star_connect", "bas_rrt_star_connect"])
def test_solves_wall_6d(name: str) -> None:
    prob = ToyProblem.wall(6)
    prob.space = "joint"
    res = _planner(name).solve(prob, Budget(time_limit=20.0, stop_at_first=True), 1)
    _assert_valid_solution(res, prob)


def test_a_star_rejects_joint_space() -> None:
    from towerbench.errors import ConfigError

    prob = ToyProblem.wall(6)
    prob.space = "joint"
    with pytest.raises(ConfigError):
        make_planner("a_star").solve(prob, Budget(time_limit=1.0), 0)


@pytest.mark.parametrize("name", OWN)
@pytest.mark.parametrize("which", ["start", "goal"])
def test_invalid_start_goal_without_search(name: str, which: str) -> None:
    prob = ToyProblem.wall(3)
    bad = np.array([0.5, 0.3, 0.5])  # inside the wall
    if which == "start":
        prob.start = bad
    else:
        prob.goal = bad
    res = _planner(name).solve(prob, Budget(time_limit=5.0), 0)
    assert res.status is (Status.INVALID_START if which == "start" else Status.INVALID_GOAL)
    assert not res.success and res.iterations == 0 and prob.n_motion_checks == 0
    assert (res.collision_checks, res.motion_checks) == (prob.n_collision_checks, 0) and res.collision_checks >= 1


def test_bbirrt_extra_diagnostics() -> None:
    prob = ToyProblem.wall(3)
    res = _planner("bbirrt").solve(prob, Budget(time_limit=5.0, max_iterations=600), 2)
    assert res.success
    trees = res.extra["trees"]
    assert len(trees) == 2
    for (nodes, parents), size in zip(trees, res.tree_sizes, strict=True):
        assert nodes.shape == (size, 3) and parents.shape == (size,)
        assert parents[0] == -1 and np.all(parents[1:] >= 0) and np.all(parents < size)
        assert prob.is_valid_batch(nodes).all()
    assert 0 < len(res.extra["bas_probes"]) <= 4000
    ell = res.extra["ellipsoid"]
    assert ell is not None and ell["c_best"] >= ell["c_min"] > 0
    assert np.allclose(ell["rotation"][:, 0] * ell["c_min"], prob.goal - prob.start)
    assert res.progress and all(b[1] < a[1] for a, b in zip(res.progress, res.progress[1:], strict=False))


@pytest.mark.parametrize("seed", range(6))
def test_rewiring_never_raises_a_cost(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(100 + seed)
    dim = 3 if seed % 2 == 0 else 6
    boxes = []
    for _ in range(int(rng.integers(1, 6))):  # random box obstacles away from start/goal
        lo = rng.uniform(0.25, 0.65, dim)
        boxes.append(np.stack([lo, lo + rng.uniform(0.05, 0.2, dim)]))
    prob = ToyProblem(dim, boxes=np.array(boxes))
    if not (prob.is_valid(prob.start) and prob.is_valid(prob.goal)):
        pytest.skip("random obstacle covers start/goal")
    seen: dict[str, int] = {"rewires": 0}
    trees: dict[int, Tree] = {}
    original = Tree.rewire

    def checked(self: Tree, i: int, new_parent: int, new_cost: float) -> None:
        before = float(self.cost[i])
        original(self, i, new_parent, new_cost)
        # the planner only rewires to a cheaper parent, and the node gets exactly the cost it was given
        # (Tree.rewire clamps a higher one, which would silently break the cost/edge invariant)
        assert new_cost < before
        assert self.cost[i] == pytest.approx(new_cost, abs=1e-12)
        _assert_costs_consistent(self)
        trees[id(self)] = self
        seen["rewires"] += 1

    monkeypatch.setattr(Tree, "rewire", checked)
    name = ["bbirrt", "rrt_star_connect", "informed_rrt_star"][seed % 3]
    res = _planner(name).solve(prob, Budget(time_limit=60.0, max_iterations=400), rng)
    assert seen["rewires"] > 0
    # costs-to-come stay consistent with the tree edges after all inserts, rewires and prunes
    assert sum(res.tree_sizes) > 50
    for tree in trees.values():
        _assert_costs_consistent(tree)
    if res.success:  # the reported cost is the sum of the path's edges
        assert res.cost == pytest.approx(float(np.linalg.norm(np.diff(res.path, axis=0), axis=1).sum()))


@pytest.mark.parametrize("name,dim", [("bbirrt", 3), ("bbirrt", 6), ("informed_rrt_star", 3), ("a_star", 3)])
def test_bit_identical_in_fresh_processes(name: str, dim: int) -> None:
    code = (
        "import numpy as np\n"
        "from towerbench.planner import Budget, make_planner\n"
        "from towerbench.testing import ToyProblem\n"
        f"p = ToyProblem.wall({dim})\n"
        f"kw = {{'iter_max': None}} if {name!r} != 'a_star' else {{}}\n"
        f"r = make_planner({name!r}, **kw).solve(p, Budget(time_limit=60.0, stop_at_first=True),"
        " np.random.default_rng(1234))\n"
        "print(r.status.value, r.path.tobytes().hex())\n"
    )
    outs = _two_fresh_processes(code)
    assert outs[0].startswith("exact ")
    assert outs[0] == outs[1]
    # …and with max_iterations (the other deterministic mode), in-process
    if name != "a_star":
        paths = [
            _planner(name)
            .solve(ToyProblem.wall(dim), Budget(time_limit=60.0, max_iterations=1500), np.random.default_rng(7))
            .path
            for _ in range(2)
        ]
        assert paths[0] is not None and np.array_equal(paths[0], paths[1])


@pytest.mark.parametrize("name", ["bbirrt", "informed_rrt_star"])
def test_informed_phase_improves_cost_with_time_budget(name: str) -> None:
    prob = ToyProblem.wall(3)
    seen: list[tuple[float, float]] = []
    budget = Budget(time_limit=1.5)
    res = _planner(name).solve(prob, budget, 3, progress=lambda t, c: seen.append((t, c)))
    _assert_valid_solution(res, prob)
    assert seen == res.progress and len(seen) >= 2
    first = res.progress[0][1]
    assert res.cost < first - 1e-6
    assert res.cost < 1.1 * WALL_OPT_3D  # close to the optimum within 1.5 s
    assert res.cost >= WALL_OPT_3D - 1e-6
    assert budget.time_limit <= res.time_s <= budget.time_limit + SLACK_S  # ran to the deadline, stopped at it


def test_a_star_close_to_optimum() -> None:
    prob = ToyProblem.wall(3)
    res = make_planner("a_star").solve(prob, Budget(time_limit=30.0), 0)
    _assert_valid_solution(res, prob)
    # 26-connected grid paths are ≤ ~8 % longer than straight lines; the optimum passes the hole edge
    assert WALL_OPT_3D - 1e-9 <= res.cost <= 1.1 * WALL_OPT_3D
    fine = make_planner("a_star", resolution=0.05).solve(ToyProblem.wall(3), Budget(time_limit=30.0), 0)
    assert fine.success and fine.iterations < res.iterations  # coarser grid: fewer expansions


def test_a_star_empty_world_straight_line() -> None:
    prob = ToyProblem(3, start=np.array([0.1, 0.1, 0.1]), goal=np.array([0.9, 0.9, 0.9]))
    res = make_planner("a_star").solve(prob, Budget(time_limit=30.0), 0)
    _assert_valid_solution(res, prob)
    assert res.cost == pytest.approx(math.sqrt(3) * 0.8, rel=1e-9)  # the grid diagonal is the optimum


def test_unknown_parameter_rejected() -> None:
    from towerbench.errors import ConfigError

    with pytest.raises(ConfigError):
        make_planner("bbirrt", no_such_param=1)


def test_empty_world_bbirrt_fast_and_short() -> None:
    prob = ToyProblem(3)
    res = _planner("bbirrt").solve(prob, Budget(time_limit=10.0, stop_at_first=True), 0)
    _assert_valid_solution(res, prob)
    # the beetles lead both trees straight at each other: near-straight first solution
    assert res.cost < 1.05 * np.linalg.norm(prob.goal - prob.start)


def test_default_stop_rule_is_deterministic_in_fresh_processes() -> None:
    # bbirrt's defaults stop refine_iterations after the first connection: an iteration-based stop, so a
    # seed gives the same path in a fresh process, on the real tower problem with the compiled checker
    code = (
        "from towerbench.planner import Budget, make_planner\n"
        "from towerbench.problem import make_problem\n"
        "r = make_planner('bbirrt').solve(make_problem(2, 0), Budget(time_limit=60.0), 7)\n"
        "print(r.status.value, r.iterations, r.extra['connections'] > 0, r.path.tobytes().hex())\n"
    )
    outs = _two_fresh_processes(code)
    assert outs[0].startswith("exact ")
    assert outs[0] == outs[1]


# ---------------------------------------------------------------------------------------------- deadline
@pytest.mark.parametrize("name", OWN)
def test_unsolvable_problem_stops_at_the_deadline(name: str) -> None:
    budget = Budget(time_limit=0.4)
    params = {"resolution": 0.004} if name == "a_star" else {}  # a grid too big to exhaust in the budget
    res = _planner(name, **params).solve(_enclosed_goal(), budget, 0)
    assert not res.success and res.status is Status.TIMEOUT and res.path is None
    assert budget.time_limit <= res.time_s <= budget.time_limit + SLACK_S


@pytest.mark.parametrize(
    "params",
    [
        {"step_size": 1e-300},  # legal (> 0) but below the float resolution of the states: no step moves
        {"bas_max_redraws": 10**9, "bas_phase_iterations": 10**9},  # the beetle cannot move: endless redraws
    ],
    ids=["tiny-step", "caged-beetle"],
)
def test_bbirrt_that_cannot_progress_stops_at_the_deadline(params: dict) -> None:
    budget = Budget(time_limit=0.4)
    res = _planner("bbirrt", **params).solve(_enclosed_start(), budget, 0)
    assert not res.success and res.status is Status.TIMEOUT
    assert budget.time_limit <= res.time_s <= budget.time_limit + SLACK_S


def test_connect_with_a_zero_step_does_not_spin() -> None:
    # step_size = 0 is rejected by the spec; forced past it, the greedy Connect loop (which once spun
    # forever adding nodes in place) adds nothing and the search ends at the deadline
    planner = _planner("bbirrt")
    planner.params["step_size"] = 0.0
    budget = Budget(time_limit=0.3)
    res = planner.solve(ToyProblem.wall(3), budget, 0)
    assert res.status is Status.TIMEOUT and res.time_s <= budget.time_limit + SLACK_S
    assert res.tree_sizes == [1, 1]


def test_deadline_expired_before_the_search_returns_at_once() -> None:
    # the deadline, not a clock of the planner's own, stops every loop: an expired one stops at the first poll
    for name in SAMPLING:
        res = _planner(name)._solve(ToyProblem.wall(3), Budget(time_limit=1.0).deadline(t0=-1e6), None, None)
        assert res.status is Status.TIMEOUT and res.iterations == 0, name


def test_a_star_exhausted_grid_is_no_path() -> None:
    budget = Budget(time_limit=60.0)
    res = make_planner("a_star", resolution=0.05).solve(_enclosed_goal(), budget, 0)
    assert res.status is Status.NO_PATH and not res.success and res.path is None
    assert res.time_s < budget.time_limit  # it proved it, it did not run out of time
    # every grid vertex reachable from the start was expanded: the free vertices outside the sealed corner
    shape = res.extra["grid_shape"]
    assert res.iterations > 0.5 * np.prod(shape)
    # stopped by the iteration cap instead, the same search is a timeout
    capped = make_planner("a_star", resolution=0.05).solve(_enclosed_goal(), Budget(60.0, max_iterations=50), 0)
    assert capped.status is Status.TIMEOUT and capped.iterations == 50


def test_a_star_rejects_a_grid_too_fine_to_allocate() -> None:
    from towerbench.errors import ConfigError

    with pytest.raises(ConfigError, match=r"planner a_star: parameter resolution=1e-06 gives a grid"):
        make_planner("a_star", resolution=1e-6).solve(ToyProblem.wall(3), Budget(time_limit=1.0), 0)
