"""``towerbench first-solution``: bbirrt's time to its first solution against OMPL RRTConnect's whole run.

Usage: ``towerbench first-solution [tables=all|[task:1,joint:2,task:2:heavy_legs,...]] [planner=bbirrt]
[baseline=ompl_rrt_connect] [seeds=5] [time_limit=2.0] [out=<file.md>]``.

Issue 11 asks, in each planning space, for bbirrt's first-solution time to stay below OMPL RRTConnect's total time with
the same checker. The leaderboard states it per table from the sweeps; this benchmark measures it side by side
and says why where it does not hold. For every table (space, region, held-out tower) it runs both planners
on each test query and seed, interleaved in one process (the same load for both, kernels warmed first),
with the protocol's trial seeds, checker (fast, exact dense re-check), resolution and steering step. The
planner stops at its first solution (``stop_at_first``: the search up to that point is the same as in a
full run); the baseline runs its own stop rule, which for RRTConnect is the first solution too.

Per table it prints the medians over queries of the per-query medians: the times, and what the two searches
cost until then — motion checks and configurations checked. The configurations checked are the shared
checker's work, so they show whether a difference comes from the search (how much it checks) or from the
planner's own overhead per check.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from towerbench import stats
from towerbench.args import parse_overrides
from towerbench.errors import ConfigError
from towerbench.experiment.config import SPACES
from towerbench.planner import Budget, make_planner

#: ``tables=all`` (the default): every screened test set in the package (:func:`screened_test_tables`).
ALL_TABLES = "all"
DEFAULTS: dict[str, object] = {
    "tables": ALL_TABLES,
    "planner": "bbirrt",
    "baseline": "ompl_rrt_connect",
    "seeds": 5,
    "time_limit": 2.0,
    "out": None,
}


@dataclass
class Row:
    """One table's medians over queries (of per-query medians over seeds); times in seconds."""

    table: str
    queries: int
    first_s: float
    baseline_s: float
    configs: float
    baseline_configs: float
    motions: float
    baseline_motions: float

    @property
    def below(self) -> bool:
        """Whether the planner's first solution comes before the baseline's total time."""
        return self.first_s < self.baseline_s


def screened_test_tables() -> list[str]:
    """Every screened test set in the package, as ``space:region[:variant]`` (the leaderboard's tables)."""
    from towerbench.resources import asset_path

    index = json.loads((asset_path("queries") / "index.json").read_text())
    out = []
    for name in sorted(index):
        parts = name.removesuffix(".json").split(".")
        if len(parts) < 2 or parts[-1] != "test" or not parts[0].startswith("region"):
            continue
        mid = parts[1:-1]  # [variant][, space]
        space = mid.pop() if mid and mid[-1] in SPACES else "task"
        variant = mid[0] if mid else None
        out.append(f"{space}:{parts[0].removeprefix('region')}" + (f":{variant}" if variant else ""))
    return out


def parse_table(spec: str) -> tuple[str, int, str | None]:
    """``"space:region[:variant]"`` → ``(space, region, variant)``."""
    parts = str(spec).split(":")
    if len(parts) not in (2, 3) or not parts[1].isdigit():
        raise ConfigError(f"first-solution: a table is space:region[:variant], got {spec!r}")
    return parts[0], int(parts[1]), parts[2] if len(parts) == 3 else None


def measure_table(spec: str, planner: str, baseline: str, seeds: int, time_limit: float) -> Row:
    """Run both planners on every test query of one table (see the module docstring).

    The baseline's trials (OMPL by default) each run in a fresh process (``isolate_trials``), as in
    ``towerbench run``.
    """
    from towerbench.experiment.problems import TowerProblems
    from towerbench.experiment.trial import run_trials

    space, region, variant = parse_table(spec)
    src = TowerProblems(region, space, 0.005, split="test", tower_variant=variant)
    try:
        src.warm_up()
        names = src.query_names()
        budgets = {planner: Budget(time_limit=time_limit, stop_at_first=True), baseline: Budget(time_limit=time_limit)}
        rec: dict[str, dict[str, dict[int, list[float]]]] = {
            p: {k: {q: [] for q in range(len(names))} for k in ("t", "c", "m")} for p in budgets
        }
        trials = run_trials(  # interleaved (query → run → planner): both see the same machine state
            {name: functools.partial(make_planner, name) for name in budgets},
            {q: functools.partial(src.problem, q) for q in range(len(names))},
            seeds,
            budget=budgets,
            seed=0,
            region=region,
        )
        for trial in trials:
            out, name, q = trial.outcome, trial.key.planner, trial.key.query
            if not out.success or out.result is None:
                continue
            first = out.result.first_solution_time_s if name == planner else out.time_s
            rec[name]["t"][q].append(float(first if first is not None else out.time_s))
            rec[name]["c"][q].append(float(out.collision_checks))
            rec[name]["m"][q].append(float(out.motion_checks))
    finally:
        src.close()
    a, b = rec[planner], rec[baseline]
    return Row(
        spec,
        len(names),
        stats.median_of_medians(a["t"]),
        stats.median_of_medians(b["t"]),
        stats.median_of_medians(a["c"]),
        stats.median_of_medians(b["c"]),
        stats.median_of_medians(a["m"]),
        stats.median_of_medians(b["m"]),
    )


def render(rows: Sequence[Row], planner: str, baseline: str, seeds: int, command: str) -> str:
    """The Markdown table and its summary line."""
    lines = [
        f"Command: `{command}` ({seeds} seeds per test query; medians over queries of per-query medians over the "
        "successful trials).",
        "",
        f"| Table | Queries | `{planner}` first solution (ms) | `{baseline}` total (ms) | Ratio | Below | "
        f"Configurations checked: `{planner}` to first / `{baseline}` | Motion checks: `{planner}` / `{baseline}` |",
        "|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r.table} | {r.queries} | {1000 * r.first_s:.1f} | {1000 * r.baseline_s:.1f} | "
            f"{r.first_s / r.baseline_s:.2f} | {'yes' if r.below else 'no'} | "
            f"{r.configs:.0f} / {r.baseline_configs:.0f} | {r.motions:.0f} / {r.baseline_motions:.0f} |"
        )
    below = [r for r in rows if r.below]
    lines += ["", f"Below in {len(below)} of {len(rows)} tables."]
    above = [r for r in rows if not r.below]
    if above:
        more = [r.table for r in above if r.configs > r.baseline_configs]
        fewer = [r.table for r in above if r.configs <= r.baseline_configs]
        lines += [
            "",
            f"Where it is not below: `{planner}` checked more configurations than `{baseline}` before its first "
            f"solution in {len(more)} of these {len(above)} tables"
            + (f" ({', '.join(more)}): there the search itself costs more" if more else "")
            + f"; in {len(fewer)}"
            + (f" ({', '.join(fewer)})" if fewer else "")
            + " it checked no more, so the difference is the planner's own work per iteration (the checker's "
            "share is the same or smaller).",
        ]
    return "\n".join(lines) + "\n"


def first_solution_main(argv: Sequence[str], out: TextIO | None = None) -> int:
    """Run the benchmark; prints the table (and writes it to ``out=`` when given)."""
    out = sys.stdout if out is None else out
    opts = parse_overrides(argv, DEFAULTS, command="first-solution")
    given = opts["tables"]
    tables = screened_test_tables() if given == ALL_TABLES else [str(t) for t in given]  # type: ignore[union-attr]
    for t in tables:
        parse_table(t)
    seeds, limit = int(opts["seeds"]), float(opts["time_limit"])  # type: ignore[arg-type]
    if seeds < 1 or not limit > 0:
        raise ConfigError("first-solution: seeds must be >= 1 and time_limit > 0")
    planner, baseline = str(opts["planner"]), str(opts["baseline"])
    make_planner(planner), make_planner(baseline)  # unknown names fail before any world is built
    t0 = time.perf_counter()
    rows = [measure_table(t, planner, baseline, seeds, limit) for t in tables]
    command = "towerbench first-solution " + " ".join(argv) if argv else "towerbench first-solution"
    text = render(rows, planner, baseline, seeds, command.strip())
    print(text, file=out, end="")
    print(f"({time.perf_counter() - t0:.0f} s)", file=out)
    if opts["out"] is not None:
        Path(str(opts["out"])).write_text(text)
    return 0
