"""Anytime comparison at matched budgets: what each planner has by 10 ms, 50 ms, 200 ms, 1 s, 2 s.

A table's "Time" column measures each planner's stop rule (bbirrt stops 10 iterations after the trees
connect, PRM* runs its whole budget), so it does not compare like with like. Here every planner is read at
the same wall-clock budgets ``b``:

* **success at b**: the trial succeeded (its returned path passed the dense re-check) *and* its first
  solution came no later than ``b``. A trial without a solution by ``b`` counts as a failure; it is never
  dropped. Every path an own planner or OMPL holds before its final one is made of motions it has checked
  with the same checker, so a solution found by ``b`` is the executable one a run stopped at ``b`` returns.
* **cost at b**: the best cost on the trial's ``progress`` curve at or before ``b`` (the planner's own
  path length in the planning space: centimetres of tool-tip travel in task space, radians in joint
  space), summarised as the median over queries of the per-query median over the trials solved by ``b``;
  the number of queries it rests on is reported with it.
* **first solution**: its own column (median over queries of per-query medians, failures excluded and
  counted in the success columns).

Reading a budget off one long run equals a separate run with that budget only for a planner whose search
does not depend on the budget's value (it polls the deadline but never plans with it) and whose progress
curve records every improvement when it happens: :func:`reading` says which, and why. A trial covers a
budget if its run's time limit reached it or it stopped on its own before it (a stop rule, a first-solution
stop, an exhausted search); trials that timed out before ``b`` do not cover ``b`` and the cell says so.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from towerbench import stats

Record = dict[str, Any]

#: Default budgets (s) of the matched-budget tables.
DEFAULT_BUDGETS: tuple[float, ...] = (0.01, 0.05, 0.2, 1.0, 2.0)
#: ``space -> (factor from the planning-space path length to the reported unit, unit)``.
COST_UNITS: dict[str, tuple[float, str]] = {"task": (100.0, "cm"), "joint": (1.0, "rad"), "task_free": (100.0, "cm")}
#: Tolerance of budget comparisons (s): a first solution at exactly ``b`` counts at ``b``.
_EPS_S = 1e-9

#: Planners whose curve is *not* equivalent to separate runs at each budget, with the reason.
SEPARATE_RUNS: dict[str, str] = {
    "ompl_prm": "its roadmap grows in a second C++ thread under a C++ termination condition, so no progress is "
    "polled: the curve holds only the final path, and a shorter run could have returned a path earlier",
    "ompl_prm_star": "as ompl_prm (C++ termination condition, no polled progress)",
}
#: Planners known to search the same way whatever the budget, with their progress recorded as it happens.
READ_OFF: dict[str, str] = {
    **{
        p: "own planner: the deadline is polled but never planned with; every improvement is recorded when found"
        for p in ("bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "informed_rrt_star", "learned")
    },
    "a_star": "deterministic grid search that never plans with the deadline; its one path is recorded when found",
    **{
        p: "OMPL planner under a Python termination condition that polls bestCost(): improvements are recorded at "
        "the poll after them (sub-millisecond), and the planner never plans with the time limit"
        for p in (
            "ompl_rrt_connect",
            "ompl_rrt",
            "ompl_rrt_star",
            "ompl_informed_rrt_star",
            "ompl_sorrt_star",
            "ompl_bit_star",
            "ompl_aorrtc",
            "ompl_kpiece1",
            "ompl_bkpiece1",
            "ompl_lbkpiece1",
            "ompl_fmt",
            "ompl_bfmt",
        )
    },
}


@dataclass(frozen=True)
class Reading:
    """How a planner's budget cells are obtained.

    Attributes:
        read_off: The curve of one run equals separate runs at each budget.
        reason: Why (or why not).
    """

    read_off: bool
    reason: str


def reading(planner: str) -> Reading:
    """Whether ``planner``'s matched-budget cells read off its progress curve equal separate runs, and why."""
    if planner in SEPARATE_RUNS:
        return Reading(False, SEPARATE_RUNS[planner])
    if planner in READ_OFF:
        return Reading(True, READ_OFF[planner])
    return Reading(False, "plugin planner not audited: unknown whether its search depends on the budget value")


def query_key(record: Mapping[str, Any]) -> Hashable:
    """The query a trial belongs to, for pairing across planners: its query file, split, index and content hash."""
    return (record.get("query_file"), record.get("split"), int(record["query"]), record.get("query_hash"))


def first_solution_s(record: Mapping[str, Any]) -> float | None:
    """When the trial's first solution appeared (None without a successful path)."""
    if not record.get("executable"):
        return None
    t = record.get("first_solution_time_s")
    if t is None and record.get("progress"):
        t = record["progress"][0][0]
    return float(record["time_s"] if t is None else t)


def covers(record: Mapping[str, Any], budget: float) -> bool:
    """Whether the trial says what a run with ``budget`` seconds would have returned.

    True when its time limit reached ``budget`` (or it had none) or it stopped on its own before ``budget``.
    """
    limit = record.get("time_limit")
    if limit is None or float(limit) >= budget - _EPS_S:
        return True
    return record.get("status") != "timeout" and float(record["time_s"]) <= budget + _EPS_S


def solved_by(record: Mapping[str, Any], budget: float) -> bool:
    """Success at ``budget``: a successful trial whose first solution came no later than ``budget``."""
    t = first_solution_s(record)
    return t is not None and t <= budget + _EPS_S


def cost_by(record: Mapping[str, Any], budget: float) -> float:
    """Best cost at or before ``budget`` in the reported unit (:data:`COST_UNITS`); NaN if not solved by then."""
    if not solved_by(record, budget):
        return math.nan
    scale = COST_UNITS.get(str(record.get("space")), (1.0, ""))[0]
    best = stats.best_by(record.get("progress") or [], budget, tol=_EPS_S)
    if math.isnan(best):  # a planner that reports no curve: its final path, found by the budget
        final = record.get("planner_cost")
        return math.nan if final is None else scale * float(final)
    return scale * best


@dataclass(frozen=True)
class BudgetCell:
    """One variant's figures at one budget.

    Attributes:
        budget_s: The budget.
        trials: Trials of the variant.
        covered: Trials that cover the budget (:func:`covers`); the others are left out and counted here.
        solved: Covered trials solved by the budget.
        success_pct: ``100 · solved / covered`` (NaN when none covers).
        cost: Median over queries of the per-query median cost at the budget (solved trials; NaN if none).
        cost_queries: Queries the cost rests on.
    """

    budget_s: float
    trials: int
    covered: int
    solved: int
    success_pct: float
    cost: float
    cost_queries: int


def budget_cell(trials: Sequence[Record], budget: float) -> BudgetCell:
    """The success and cost of ``trials`` at ``budget`` (see the module docstring)."""
    cov = [t for t in trials if covers(t, budget)]
    solved = [t for t in cov if solved_by(t, budget)]
    by_query: dict[Hashable, list[float]] = {}
    for t in solved:
        by_query.setdefault(query_key(t), []).append(cost_by(t, budget))
    medians = stats.per_query_medians(by_query)
    cost = stats.median(list(medians.values()))
    pct = 100.0 * len(solved) / len(cov) if cov else math.nan
    return BudgetCell(float(budget), len(trials), len(cov), len(solved), pct, cost, len(medians))


def first_solution_median(trials: Sequence[Record]) -> float:
    """Median over queries of the per-query median first-solution time (successful trials; NaN if none)."""
    by_query: dict[Hashable, list[float | None]] = {}
    for t in trials:
        by_query.setdefault(query_key(t), []).append(first_solution_s(t))
    return stats.median_of_medians(by_query)


def parse_budgets(value: Any) -> tuple[float, ...]:
    """Budgets from a config value: a number, a list of numbers or a comma-separated string; sorted, unique.

    Raises:
        ValueError: An entry that is not a positive finite number, or no entry.
    """
    items = value.split(",") if isinstance(value, str) else value if isinstance(value, (list, tuple)) else [value]
    out = set()
    for item in items:
        try:
            b = float(item)
        except (TypeError, ValueError) as err:
            raise ValueError(f"budget {item!r} is not a number") from err
        if not (math.isfinite(b) and b > 0.0):
            raise ValueError(f"budget {item!r} must be a positive finite number of seconds")
        out.add(b)
    if not out:
        raise ValueError("no budget given")
    return tuple(sorted(out))
