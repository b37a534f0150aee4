"""Success means executable: a geometric path whose dense motion is singular, flips branch or collides fails.

The paths are built by hand in joint space (region 2, the start configuration of query r2-q00 with the wrist
angle θ5 changed) so that they are collision-free and geometrically valid, and only the dense manipulability
or the IK branch decides: θ5 = 0 is the wrist singularity (axes 4 and 6 aligned), the boundary between the
wrist-flip IK branches.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.errors import ConfigError
from towerbench.experiment.config import RunSpec, validate
from towerbench.experiment.results import trial_identity
from towerbench.experiment.runner import TrialRunner
from towerbench.planner import Planner, PlanResult, Status
from towerbench.problem import PlanningProblem
from towerbench.queries.model import Query, load_queries
from towerbench.world import World

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _joint_query(world: World, t5_start: float, t5_goal: float) -> Query:
    """A joint-space query that only turns the wrist (θ5) between the two angles."""
    a = np.asarray(load_queries(2)[0].start_joints, float).copy()
    a[4] = t5_start
    b = a.copy()
    b[4] = t5_goal
    return Query(0, "wrist", np.eye(3), int(rb.branch_of(a)), world.ee_position(a), world.ee_position(b), a, b)


@pytest.fixture(scope="module")
def world() -> World:
    w = World(2)
    yield w
    w.close()


def test_path_through_wrist_singularity_is_geometric_but_not_executable(world: World) -> None:
    prob = PlanningProblem(world, _joint_query(world, 1.0, -1.0), "joint", validate=True)
    path = np.stack([prob.start, prob.goal])
    assert prob.is_motion_valid(prob.start, prob.goal)
    assert prob.dense_check(path) == (True, -1)  # geometrically a fine path
    verdict = prob.executability(path)
    assert not verdict.executable
    assert verdict.reason == "singular"
    assert verdict.min_manipulability < 0.05 * rb.C_MAX
    assert 0 < verdict.index < verdict.n_dense - 1  # inside the motion, not at an endpoint
    # both endpoints are well above the threshold: only the dense motion shows the singularity
    assert min(prob.manipulability(prob.start), prob.manipulability(prob.goal)) > 0.05 * rb.C_MAX


def test_branch_flip_is_caught_even_where_no_sample_is_below_threshold(world: World) -> None:
    prob = PlanningProblem(world, _joint_query(world, 1.0, -1.0), "joint")
    verdict = prob.executability(np.stack([prob.start, prob.goal]), threshold=0.0)
    assert (verdict.executable, verdict.reason) == (False, "branch_flip")


def test_path_away_from_singularities_is_executable(world: World) -> None:
    prob = PlanningProblem(world, _joint_query(world, 0.8, 1.1), "joint")
    verdict = prob.executability(np.stack([prob.start, prob.goal]))
    assert verdict.executable and verdict.reason is None and verdict.index == -1
    assert verdict.min_manipulability >= 0.05 * rb.C_MAX
    # a threshold above the path's minimum makes the same path singular: the threshold is what decides
    high = verdict.min_manipulability / rb.C_MAX + 0.01
    assert prob.executability(np.stack([prob.start, prob.goal]), threshold=high).reason == "singular"


@pytest.mark.parametrize("bad", [-0.1, 1.0, float("nan")])
def test_threshold_outside_unit_interval_is_refused(world: World, bad: float) -> None:
    prob = PlanningProblem(world, _joint_query(world, 0.8, 1.1), "joint")
    with pytest.raises(ConfigError, match="threshold"):
        prob.executability(np.stack([prob.start, prob.goal]), threshold=bad)


# ---------------------------------------------------------------------- through the runner


class StraightLine(Planner):
    """Returns the straight start–goal path (whatever is in between; the dense re-check still applies)."""

    name = "straight_line_test"
    spaces = ("task", "joint")

    def _solve(self, problem: Any, deadline: Any, rng: np.random.Generator, progress: Any) -> PlanResult:
        path = np.stack([problem.start, problem.goal])
        return PlanResult(False, Status.EXACT, path=path, cost=problem.distance(problem.start, problem.goal))


class WristSource:
    """Query 0 turns the wrist through θ5 = 0; query 1 stays at θ5 > 0."""

    region = 2

    def __init__(self, spec: RunSpec) -> None:
        self.world = World(2)
        self.queries = [_joint_query(self.world, 1.0, -1.0), _joint_query(self.world, 0.8, 1.1)]

    def query_names(self) -> list[str]:
        return ["through_singularity", "clear"]

    def problem(self, query: int) -> PlanningProblem:
        return PlanningProblem(self.world, self.queries[query], "joint", validate=True)

    def metrics(self, problem: PlanningProblem, path: np.ndarray) -> Any:
        from towerbench.metrics import path_metrics

        return path_metrics(problem, path)

    def close(self) -> None:
        self.world.close()


def _spec(**kw: Any) -> RunSpec:
    base = dict(
        planner="rrt_star_connect",
        planner_params={},
        region=2,
        space="joint",
        time_limit=1.0,
        stop_at_first=True,
        max_iterations=None,
        runs=1,
        seed=0,
        queries=None,
        margin=0.005,
        query_file=None,
        record=False,
        progress=False,
    )
    base.update(kw)
    return RunSpec(**base)


def test_runner_records_geometric_and_executable_success(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("towerbench.experiment.runner.get_planner_class", lambda name: StraightLine)
    monkeypatch.setattr("towerbench.planner.get_planner_class", lambda name: StraightLine)  # the spec resolves params
    records = {r["query_name"]: r for r in TrialRunner(_spec(), tmp_path, problem_factory=WristSource).run()}
    bad, good = records["through_singularity"], records["clear"]
    assert bad["geometric_success"] is True and bad["executable"] is False
    assert bad["execution_failure"] == "singular"
    assert bad["min_dense_manipulability"] < 0.05 * rb.C_MAX
    assert bad["manipulability_threshold"] == 0.05
    assert good["geometric_success"] is True and good["executable"] is True
    assert good["execution_failure"] is None
    assert good["min_dense_manipulability"] >= 0.05 * rb.C_MAX


def test_threshold_is_part_of_the_trial_identity() -> None:
    rec = {"planner": "bbirrt", "region": 1, "query": 0, "manipulability_threshold": 0.05}
    assert trial_identity(rec) != trial_identity({**rec, "manipulability_threshold": 0.1})


@pytest.mark.parametrize("bad", [1.5, -0.01, "abc", True])
def test_config_refuses_bad_threshold(bad: Any) -> None:
    with pytest.raises(ConfigError, match="manipulability_threshold"):
        validate({"planner": {"name": "bbirrt"}, "region": 1, "manipulability_threshold": bad})


def test_config_default_threshold() -> None:
    assert validate({"planner": {"name": "bbirrt"}, "region": 1}).manipulability_threshold == 0.05
