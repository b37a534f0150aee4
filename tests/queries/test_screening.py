"""Query screening: endpoints above the floor, feasibility decided by the oracle, difficulty labels, disjoint splits.

Runs on region 2's legacy frozen queries, which include the defects the screening exists for (endpoints below
the manipulability floor), with a coarse A* oracle so that each test takes about a second.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.errors import AssetError, ConfigError
from towerbench.experiment.config import validate
from towerbench.experiment.trial import trial_seed
from towerbench.planner import Planner, PlanResult, Status
from towerbench.problem import PlanningProblem
from towerbench.queries.model import QUERY_SET_SPLITS, Query, load_queries, load_split, save_split, split_file_name
from towerbench.queries.screening import (
    ENDPOINT_MANIPULABILITY_FLOOR,
    NOT_ORACLES,
    OracleSpec,
    assert_disjoint,
    assign_splits,
    endpoint_rejection,
    label_query,
    oracle_solve,
    screen_candidates,
)
from towerbench.world import World

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: A coarse, quick oracle for the tests (the generator's default is a 1 cm grid).
COARSE = (OracleSpec("a_star", {"resolution": 0.02}, time_limit=30.0),)
#: An oracle that cannot solve anything blocked (one A* expansion).
CRIPPLED = (OracleSpec("a_star", {"resolution": 0.02}, time_limit=30.0, max_iterations=1),)


@pytest.fixture(scope="module")
def world() -> World:
    w = World(2)
    yield w
    w.close()


@pytest.fixture(scope="module")
def legacy() -> dict[str, Query]:
    return {q.name: q for q in load_queries(2)}


def _unjointed(q: Query) -> Query:
    """A candidate as the generator draws it: positions, rotation and branch, no joints."""
    return dataclasses.replace(q, start_joints=np.full(6, np.nan), goal_joints=np.full(6, np.nan))


def _min_end_manipulability(world: World, q: Query) -> float:
    p = PlanningProblem(world, q, "task")
    return min(p.manipulability(p.to_joints(x)) for x in (p.start, p.goal)) / rb.C_MAX


def test_legacy_singular_endpoint_is_rejected(world: World, legacy: dict[str, Query]) -> None:
    q = legacy["r2-q05"]  # the goal is at 0.019 C_MAX: every planner's path is singular there
    assert _min_end_manipulability(world, q) < 0.05
    p = PlanningProblem(world, q, "task")
    assert endpoint_rejection(p, PlanningProblem(world, q, "task", collision="exact")) == "singular_endpoint"
    good = legacy["r2-q01"]
    assert endpoint_rejection(PlanningProblem(world, good, "task")) is None


def test_screening_keeps_only_oracle_solved_queries_above_the_floor(world: World, legacy: dict[str, Query]) -> None:
    names = ["r2-q05", "r2-q01", "r2-q02", "r2-q03", "r2-q00"]
    kept, counts = screen_candidates(
        world, [_unjointed(legacy[n]) for n in names], n=10, oracles=COARSE, blocked_fraction=0.5
    )
    assert counts.candidates == len(names)
    assert counts.singular_endpoint == 2  # r2-q05 and r2-q00 (0.085 < 0.1)
    assert counts.kept == len(kept) == 3
    for q, label in kept:
        assert _min_end_manipulability(world, q) >= ENDPOINT_MANIPULABILITY_FLOOR
        assert np.isfinite(q.start_joints).all() and np.isfinite(q.goal_joints).all()
        p = PlanningProblem(world, q, "task")
        assert label.straight_line_free == p.is_motion_valid(p.start, p.goal) == q.straight_line_free
        assert label.detour_ratio >= 1.0
        assert label.oracle == ("straight_line" if label.straight_line_free else "a_star")
    blocked = [label for _, label in kept if not label.straight_line_free]
    assert blocked and all(label.detour_ratio > 1.0 for label in blocked)


def test_feasibility_is_decided_by_the_oracle(world: World, legacy: dict[str, Query]) -> None:
    cands = [_unjointed(legacy["r2-q01"]), _unjointed(legacy["r2-q02"])]  # blocked, free
    kept, counts = screen_candidates(world, cands, n=10, oracles=CRIPPLED, blocked_fraction=0.5)
    # the blocked query is dropped and counted when the oracle cannot solve it; the free one needs no oracle
    assert counts.unsolved == 1
    assert [q.start_position.tolist() for q, _ in kept] == [legacy["r2-q02"].start_position.tolist()]
    p = PlanningProblem(world, legacy["r2-q01"], "task")
    assert label_query(p, CRIPPLED) is None
    assert label_query(p, COARSE) is not None


def _probe_factory(draws: list[float], crash: bool = False) -> Callable[..., Planner]:
    """``make_planner`` stand-in: a planner that records its stream's first draw and solves nothing (or crashes)."""

    class Probe(Planner):
        name = "probe"

        def _solve(self, problem: Any, deadline: Any, rng: np.random.Generator, progress: Any) -> PlanResult:
            draws.append(float(rng.random()))
            if crash:
                raise ValueError("probe crashed")
            return PlanResult(False, Status.TIMEOUT)

    return lambda name, **params: Probe()


def test_oracle_trials_are_seeded_by_the_trial_seed(
    world: World, legacy: dict[str, Query], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each oracle call is a run_trials trial: stream ``trial_seed(seed, region, query id, run 0)``."""
    draws: list[float] = []
    monkeypatch.setattr("towerbench.queries.screening.make_planner", _probe_factory(draws))
    q = legacy["r2-q01"]  # blocked
    assert oracle_solve(PlanningProblem(world, q, "task"), (OracleSpec("probe"),), seed=7) is None
    assert draws == [trial_seed(7, 2, q.id, 0)[1].random()]


def test_a_crashing_oracle_is_an_error_not_an_unsolved_query(
    world: World, legacy: dict[str, Query], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("towerbench.queries.screening.make_planner", _probe_factory([], crash=True))
    with pytest.raises(RuntimeError, match="oracle probe crashed on query 'r2-q01': ValueError: probe crashed"):
        oracle_solve(PlanningProblem(world, legacy["r2-q01"], "task"), (OracleSpec("probe"),))


@pytest.mark.parametrize("name", sorted(NOT_ORACLES))
def test_ranked_planners_cannot_be_oracles(name: str) -> None:
    with pytest.raises(ConfigError, match="cannot be an oracle"):
        OracleSpec(name)


def test_narrow_passage_label_uses_the_inflated_tower(legacy: dict[str, Query]) -> None:
    q = legacy["r2-q03"]
    with World(2) as plain, World(2, margin=0.005 + 0.2) as fat:
        label = label_query(PlanningProblem(plain, q, "task"), COARSE, PlanningProblem(fat, q, "task"))
    assert label is not None and label.narrow_passage  # 20 cm of inflation closes every route


def test_splits_are_disjoint(legacy: dict[str, Query]) -> None:
    qs = list(legacy.values())
    parts = assign_splits(qs, region=2)
    assert set(parts) == set(QUERY_SET_SPLITS)
    assert sum(len(v) for v in parts.values()) == len(qs)
    tuning = {q.name for q in parts["tuning"]}
    assert tuning and tuning.isdisjoint(q.name for q in parts["test"])
    # a renamed copy of a tuning query in the test split is still the same query
    leak = dataclasses.replace(parts["tuning"][0], id=99, name="renamed")
    with pytest.raises(ConfigError, match="both splits"):
        assert_disjoint({"tuning": parts["tuning"], "test": [*parts["test"], leak]})


def test_split_files_round_trip_and_are_hash_checked(tmp_path: Path, legacy: dict[str, Query]) -> None:
    label = {"straight_line_free": False, "detour_ratio": 1.07, "narrow_passage": False, "oracle": "a_star"}
    qs = [dataclasses.replace(legacy["r2-q01"], difficulty=label)]
    path = save_split(2, "test", qs, directory=tmp_path, meta={"screening": {"seed": 0}})
    assert path.name == "region2.test.json" == split_file_name(2, "test")
    assert split_file_name(1, "test", "joint", "bolts3") == "region1.bolts3.joint.test.json"
    back = load_split(2, "test", directory=tmp_path)
    assert back[0].difficulty == label and np.allclose(back[0].start_position, qs[0].start_position)
    doc = json.loads(path.read_text())
    doc["queries"][0]["difficulty"]["detour_ratio"] = 1.0
    path.write_text(json.dumps(doc))
    with pytest.raises(AssetError, match="corrupt"):
        load_split(2, "test", directory=tmp_path)
    with pytest.raises(AssetError, match="gen-queries region=2"):
        load_split(2, "tuning", directory=tmp_path)


def test_legacy_sets_keep_their_hashes() -> None:
    assert len(load_queries(2)) == 24  # the committed results reference these: unchanged by the new fields


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"split": "train"}, "split must be one of"),
        ({"split": "test", "query_file": "named"}, "both choose the queries"),
        ({"tower_variant": "bolts3"}, "held-out test set"),
        ({"split": "test", "tower_variant": "nope"}, "unknown tower_variant"),
    ],
)
def test_config_refuses_bad_split_or_variant(overrides: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        validate({"planner": {"name": "bbirrt"}, "region": 1, **overrides})


def test_run_on_a_split_records_it_and_executable_success(
    tmp_path: Path, legacy: dict[str, Query], monkeypatch: pytest.MonkeyPatch
) -> None:
    from towerbench.experiment.runner import TrialRunner

    assets = tmp_path / "queries"
    save_split(2, "test", [legacy["r2-q01"], legacy["r2-q05"]], directory=assets)
    monkeypatch.setattr("towerbench.queries.model.asset_path", lambda name: assets)
    spec = validate(
        {
            "planner": {"name": "rrt_star_connect"},
            "region": 2,
            "split": "test",
            "time_limit": 2.0,
            "stop_at_first": True,
            "record": False,
            "progress": False,
        }
    )
    records = {r["query_name"]: r for r in TrialRunner(spec, tmp_path / "out").run()}
    assert {r["split"] for r in records.values()} == {"test"}
    ok, singular_goal = records["r2-q01"], records["r2-q05"]
    assert ok["geometric_success"] and ok["executable"] and ok["execution_failure"] is None
    # r2-q05's goal is below the execution threshold: geometrically solved, never executable
    assert singular_goal["geometric_success"] and not singular_goal["executable"]
    assert singular_goal["execution_failure"] == "singular"
