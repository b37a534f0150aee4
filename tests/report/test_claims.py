"""The claims table is generated from the records: change the records and the verdict changes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from towerbench.planner import Budget, make_planner
from towerbench.report import claims, data, tables
from towerbench.testing import ToyProblem


def _records(bbi_failures: int) -> list[dict]:
    recs = []
    for planner, t, c in (("bbirrt", 0.1, 30.0), ("a_star", 0.5, 29.0)):
        for q in range(3):
            for k in range(4):
                ok = not (planner == "bbirrt" and q * 4 + k < bbi_failures)
                recs.append(
                    {
                        "planner": planner,
                        "planner_params": {},
                        "region": 1,
                        "query": q,
                        "space": "task",
                        "seed": k,
                        "run": k,
                        "executable": ok,
                        "geometric_success": ok,
                        "time_s": t * (1 + 0.1 * q + 0.01 * k),
                        "first_solution_time_s": t if ok else None,
                        "cost_cm": c + q if ok else None,
                        "min_manipulability": 0.01,
                        "collision_checks": 10,
                        "status": "exact" if ok else "timeout",
                        "progress": [[t, (c + q) / 100]] if ok else [],
                    }
                )
    return recs


def _verdicts(recs: list[dict]) -> dict[str, str]:
    groups = data.group_trials(recs)
    rows = {r: tables.region_rows(r, g, n_boot=1) for r, g in groups.items()}
    return {c.claim: c.verdict for c in claims.claims(rows, [])}


def test_verdicts_follow_the_records() -> None:
    good = _verdicts(_records(0))
    assert good["100 % success rate"] == claims.HOLDS
    assert good["cost close to A*"] == claims.HOLDS  # 31/30 cm
    assert good["singularity avoidance"] == claims.UNTESTABLE  # no Test B runs
    bad = _verdicts(_records(2))
    assert bad["100 % success rate"] == claims.FAILS


def test_split_selection_and_readme_block(tmp_path: Path) -> None:
    recs = [{"split": "test", "x": 1}, {"split": "tuning", "x": 2}]
    chosen, label = claims.select_split(recs, "test")
    assert chosen == [recs[0]] and label == "test split"
    assert claims.select_split([{"x": 1}], "test")[1].startswith("all queries")
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{claims.BEGIN}\nold\n{claims.END}\ntail\n")
    assert claims.update_readme(readme, ["| new |"])
    assert readme.read_text() == f"intro\n{claims.BEGIN}\n| new |\n{claims.END}\ntail\n"
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="claims"):
        claims.update_readme(readme, [])


def test_objective_cost_switch_changes_what_the_tree_minimises() -> None:
    """objective_cost=true: choose-parent/rewire minimise d·(1 + αR̄ + (1−α)M̄); the curve stays path length."""
    problem = ToyProblem.wall(3)
    plain = make_planner("bbirrt", refine_iterations=200).solve(problem, Budget(5.0, None, False), 3)
    obj = make_planner("bbirrt", refine_iterations=200, objective_cost=True).solve(problem, Budget(5.0, None, False), 3)
    assert plain.success and obj.success
    assert plain.path is not None and obj.path is not None
    assert not np.array_equal(np.asarray(plain.path), np.asarray(obj.path))
    assert obj.progress[-1][1] == pytest.approx(obj.cost)  # the curve reports the returned path's length


def _named_row(query: str, planner: str, pct: float, reasons: dict[str, int], wp: float = math.nan) -> dict:
    return {
        "query_name": query,
        "planner": planner,
        "label": planner,
        "execution_pct": pct,
        "execution_trials": 5,
        "execution_reasons": reasons,
        "execution_waypoints_pct": wp,
        "min_manipulability_mean": 0.01,
    }


def test_named_claims_a_tie_is_no_advantage_and_test_b_execution_is_judged() -> None:
    named = [
        _named_row("test_a", "bbirrt", 100.0, {"ok": 5}),
        _named_row("test_a", "rrt_star_connect", 100.0, {"ok": 5}),
        _named_row("test_b", "bbirrt", 0.0, {"singular": 5}, wp=60.0),
        _named_row("test_b", "rrt_star_connect", 60.0, {"ok": 3, "singular": 2}),
    ]
    by = {c.claim: c for c in claims.claims({}, named)}
    a = by["highest execution success (Table 6)"]
    assert a.verdict == claims.FAILS and "no advantage" in a.reason
    b = by["executes where baselines fall into singularities"]
    assert b.verdict == claims.FAILS and "singular 5" in b.reason and "waypoints 60 %" in b.ours
    named[2] = _named_row("test_b", "bbirrt", 80.0, {"ok": 4, "singular": 1})
    assert {c.claim: c for c in claims.claims({}, named)}[b.claim].verdict == claims.HOLDS


def test_the_readme_quotes_the_committed_claims_table_word_for_word() -> None:
    repo = Path(__file__).resolve().parents[2]
    readme = (repo / "README.md").read_text(encoding="utf-8")
    block = readme.split(claims.BEGIN, 1)[1].split(claims.END, 1)[0].strip("\n")
    assert "| Claim | Where |" in block
    assert block in (repo / "leaderboard" / "index.md").read_text(encoding="utf-8")
