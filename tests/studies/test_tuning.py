"""The tuning rule of ``towerbench tune`` on hand-made records (no planning): scores, choice, the doc block."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from towerbench.errors import ConfigError
from towerbench.studies import tuning


def rec(query: int, success: bool, cost: float | None, time: float, region: int = 1) -> dict:
    return {"region": region, "query": query, "executable": success, "cost_cm": cost, "time_s": time}


ORACLE = {(1, 0): 10.0, (1, 1): 20.0}


def test_score_is_per_query_then_across_queries() -> None:
    records = [
        rec(0, True, 11.0, 0.010),
        rec(0, True, 13.0, 0.030),
        rec(0, False, None, 0.500),
        rec(1, True, 22.0, 0.020),
        rec(1, True, 26.0, 0.040),
        rec(1, True, 30.0, 0.060),
    ]
    s = tuning.score("refine_iterations", 10, records, ORACLE)
    assert s.trials == 6 and s.queries == 2
    assert s.success == pytest.approx(5 / 6)
    # query 0: median(1.1, 1.3) = 1.2; query 1: median(1.1, 1.3, 1.5) = 1.3 -> median 1.25
    assert s.relative_cost == pytest.approx(1.25)
    # query 0: median(0.01, 0.03, 0.5) = 0.03; query 1: 0.04 -> 0.035
    assert s.time_median_s == pytest.approx(0.035)


def S(value: int, success: float, cost: float, time: float) -> tuning.SettingScore:
    return tuning.SettingScore("refine_iterations", value, 50, success, cost, time, 10)


def test_choose_success_first_then_cost_tolerance_then_time() -> None:
    scores = [
        S(0, 1.00, 1.20, 0.003),  # fast but expensive
        S(10, 1.00, 1.015, 0.012),  # within 2 % of the lowest cost: tied, and faster than 40
        S(40, 1.00, 1.00, 0.050),
        S(80, 0.90, 0.95, 0.100),  # cheapest, but it fails more often
    ]
    assert tuning.choose(scores).value == 10
    # one trial of slack on success (1/50): 0.98 still counts as the best success
    assert tuning.choose([S(5, 0.98, 1.0, 0.001), S(10, 1.0, 1.0, 0.01)]).value == 5
    assert tuning.choose([S(5, 0.96, 1.0, 0.001), S(10, 1.0, 1.0, 0.01)]).value == 10
    # a setting that never succeeds has no cost; it cannot win on time alone
    assert tuning.choose([S(0, 0.0, math.nan, 0.001), S(10, 1.0, 1.3, 0.5)]).value == 10
    # times within 25 % of the fastest are tied: the current default wins the tie, else the fastest
    tied = [S(3, 1.0, 1.0, 0.054), S(10, 1.0, 1.0, 0.066), S(30, 1.0, 1.0, 0.060)]
    assert tuning.choose(tied, default=10).value == 10
    assert tuning.choose(tied).value == 3
    assert tuning.choose([S(3, 1.0, 1.0, 0.040), S(10, 1.0, 1.0, 0.066)], default=10).value == 3
    with pytest.raises(ConfigError):
        tuning.choose([])


def test_doc_block_is_replaced_in_place(tmp_path: Path) -> None:
    doc = tmp_path / "planners.md"
    doc.write_text("# Planners\n\nbefore\n")
    scores = [S(0, 1.0, 1.2, 0.003), S(10, 1.0, 1.01, 0.012)]
    chosen = {"refine_iterations": tuning.choose(scores)}
    tuning.write_doc(doc, tuning.render_table(scores, chosen, {"refine_iterations": 10}))
    first = doc.read_text()
    assert first.startswith("# Planners\n\nbefore\n") and first.count(tuning.BEGIN) == 1
    assert "| `refine_iterations` | 10 | 50 | 10 | 100.0 | 1.010 | 12.0 | **chosen**, current default |" in first
    assert "chosen 10, which matches the code's default (10)" in first
    chosen = {"refine_iterations": scores[0]}
    tuning.write_doc(doc, tuning.render_table(scores, chosen, {"refine_iterations": 10}))
    second = doc.read_text()
    assert second.count(tuning.BEGIN) == 1 and "chosen 0, which differs from the code's default (10)" in second


def test_unknown_parameter_is_refused() -> None:
    with pytest.raises(ConfigError, match="cannot tune"):
        tuning.tune(params=["step_size"])
