"""Matched-budget reading on a small result set computed by hand."""

from __future__ import annotations

import math
from typing import Any

import pytest

from towerbench.experiment.settings import PlannerSetting
from towerbench.report import budgets
from towerbench.report import pages as leaderboard_pages


def rec(query: int, success: bool, time_s: float, progress: list[list[float]], **kw: Any) -> dict[str, Any]:
    """A trial record with just the fields the matched-budget reading uses (task space: costs in m)."""
    first = progress[0][0] if success else None
    base = {
        "planner": "bbirrt",
        "planner_params": {},
        "region": 2,
        "space": "task",
        "query": query,
        "executable": success,
        "status": "exact" if success else "timeout",
        "time_s": time_s,
        "time_limit": 2.0,
        "first_solution_time_s": first,
        "progress": progress,
        "planner_cost": progress[-1][1] if progress else None,
    }
    return {**base, **kw}


#: A: query 0, first at 20 ms (0.50 m), better at 300 ms (0.40 m). B: query 0, no solution in 2 s.
#: C: query 1, first at 4 ms (0.60 m), better at 40 ms (0.30 m), stopped by its own rule at 50 ms.
#: D: query 1, a run with a 0.1 s limit that timed out without a solution.
TRIALS = [
    rec(0, True, 0.5, [[0.02, 0.5], [0.3, 0.4]]),
    rec(0, False, 2.0, []),
    rec(1, True, 0.05, [[0.004, 0.6], [0.04, 0.3]]),
    rec(1, False, 0.1, [], time_limit=0.1),
]


def test_cells_by_hand() -> None:
    c10, c50, c1000 = (budgets.budget_cell(TRIALS, b) for b in (0.01, 0.05, 1.0))
    # 10 ms: all four cover it, only C has a solution (60 cm) -> 25 %
    assert (c10.covered, c10.solved, c10.success_pct) == (4, 1, 25.0)
    assert c10.cost == pytest.approx(60.0) and c10.cost_queries == 1
    # 50 ms: D's 0.1 s limit still covers it; A (50 cm) and C (30 cm) -> 50 %, median of {50, 30} = 40
    assert (c50.covered, c50.solved, c50.success_pct) == (4, 2, 50.0)
    assert c50.cost == pytest.approx(40.0) and c50.cost_queries == 2
    # 1 s: D timed out at 0.1 s and does not say what a 1 s run would do; A 40 cm, C 30 cm (final, it stopped)
    assert (c1000.covered, c1000.solved) == (3, 2)
    assert c1000.success_pct == pytest.approx(200.0 / 3.0)
    assert c1000.cost == pytest.approx(35.0)


def test_a_failure_is_counted_never_dropped() -> None:
    assert budgets.budget_cell(TRIALS[:2], 2.0).success_pct == 50.0  # B fails at every budget
    assert math.isnan(budgets.cost_by(TRIALS[1], 2.0)) and not budgets.solved_by(TRIALS[1], 2.0)
    assert budgets.budget_cell([TRIALS[1]], 0.01).cost_queries == 0


def test_first_solution_median_over_queries() -> None:
    # query 0: A's 20 ms (B failed); query 1: C's 4 ms -> median of {0.02, 0.004}
    assert budgets.first_solution_median(TRIALS) == pytest.approx(0.012)


def test_joint_space_costs_stay_in_radians() -> None:
    r = rec(0, True, 0.2, [[0.1, 2.5]], space="joint")
    assert budgets.cost_by(r, 1.0) == pytest.approx(2.5)


def test_parse_budgets() -> None:
    assert budgets.parse_budgets("1, 0.05,0.05") == (0.05, 1.0)
    assert budgets.parse_budgets([2, 0.2]) == (0.2, 2.0)
    assert budgets.parse_budgets(0.5) == (0.5,)
    for bad in ("abc", "0", "-1", "nan", []):
        with pytest.raises(ValueError):
            budgets.parse_budgets(bad)


def test_which_planners_are_read_off_their_curve() -> None:
    assert budgets.reading("bbirrt").read_off and budgets.reading("ompl_bit_star").read_off
    assert not budgets.reading("ompl_prm_star").read_off
    assert not budgets.reading("someone_elses_plugin").read_off


def test_rendered_table_caption_names_the_readings() -> None:
    prm = [dict(t, planner="ompl_prm_star") for t in TRIALS]
    # one row per planner (D's shorter limit would make it a row of its own in the leaderboard)
    groups = {PlannerSetting("bbirrt", "task", "{}"): TRIALS, PlannerSetting("ompl_prm_star", "task", "{}"): prm}
    rows = leaderboard_pages.budget_rows(groups, (0.01, 1.0))
    text = "\n".join(leaderboard_pages.render_budget_markdown(rows, (0.01, 1.0)))
    bbi = next(ln for ln in text.splitlines() if ln.startswith("| BBI-RRT* Connect"))
    cells = [c.strip() for c in bbi.strip("|").split("|")]
    assert cells[1:7] == ["4", "0.012", "25", "60.00 (1/2 q)", "67 (3/4 cover)", "35.00"]
    assert cells[7] == "yes"
    assert "Read off here: `bbirrt`." in text
    assert "- `ompl_prm_star`: " in text and "no ‡" in text
