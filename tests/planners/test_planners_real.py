"""Every registered planner on the real tower problem: first query of each region, dense re-check.

20 planners x 3 regions with 30 s budgets, and fresh-process determinism runs: slow (``-m slow``).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from towerbench.planner import Budget, Status, available_planners, make_planner
from towerbench.problem import make_problem
from towerbench.world import World

pytestmark = pytest.mark.slow

PLANNERS = available_planners()


@pytest.fixture(scope="module", params=[1, 2, 3])
def world(request: pytest.FixtureRequest):
    w = World(request.param)
    yield w
    w.close()


@pytest.mark.parametrize("name", PLANNERS)
def test_solves_first_query(world: World, name: str) -> None:
    problem = make_problem(world.region.id, 0, "task", world=world)
    planner = make_planner(name)
    res = planner.solve(problem, Budget(time_limit=30.0, stop_at_first=True), np.random.default_rng(0))
    assert res.success and res.status is Status.EXACT, (name, res.status)
    path = np.asarray(res.path)
    assert np.allclose(path[0], problem.start) and np.allclose(path[-1], problem.goal)
    assert problem.dense_check(path) == (True, -1)
    assert problem.n_disagreements == 0
    # the same path checked against the exact checker from scratch
    exact = make_problem(world.region.id, 0, "task", world=world, collision="exact")
    assert exact.dense_check(path) == (True, -1)


_CODE = """
import numpy as np
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem
p = make_problem(2, 1, "task")
r = make_planner({name!r}).solve(p, Budget(time_limit=30.0, stop_at_first=True), np.random.default_rng(7))
print(r.status.value, np.asarray(r.path).tobytes().hex())
"""


@pytest.mark.parametrize("name", ["bbirrt", "rrt_star_connect", "a_star", "ompl_rrt_connect", "ompl_rrt_star"])
def test_bit_identical_path_in_fresh_processes(name: str) -> None:
    outs = [
        subprocess.run(
            [sys.executable, "-c", _CODE.format(name=name)], capture_output=True, text=True, check=True, timeout=300
        ).stdout.split()
        for _ in range(2)
    ]
    assert outs[0][0] == "exact"
    assert outs[0] == outs[1]


def test_typed_status_without_search() -> None:
    from towerbench.queries.model import Query, load_queries

    with World(3) as w:
        q = load_queries(3)[0]
        leg = next(p for p in w.primitives if p.kind == "leg")
        bad = Query(
            0,
            "bad",
            q.tool_rotation,
            q.branch,
            q.start_position,
            np.asarray(leg.center),
            q.start_joints,
            np.full(6, np.nan),
        )
        problem = make_problem(3, bad, "task", world=w, validate=False)
        for name in ("bbirrt", "ompl_rrt_connect", "a_star"):
            res = make_planner(name).solve(problem, Budget(time_limit=5.0), 0)
            assert res.status is Status.INVALID_GOAL and res.iterations == 0 and not res.success
