"""Side-by-side planner timing on the legacy task-space query sets (``-m bench``: prints figures, asserts no time).

The own planners and OMPL's RRTConnect (the reference) run in one process on regions 1-3, every query of the
legacy frozen set, three seeds, their default parameters and ``Budget(time_limit=2.0)``, with the compiled
kernels warmed and the worlds built before the first timed trial. The planners take turns per (query, seed),
the turn order rotating, so load from other processes on a shared machine falls on all of them alike.

A trial is timed as the benchmark records it: ``PlanResult.time_s`` (:meth:`towerbench.planner.Planner.solve`'s
own clock, which stops before the dense re-check of the returned path) and ``first_solution_time_s``; the wall
time of the whole ``solve`` call (re-check included) is printed beside it. As in the benchmark runner, OMPL
trials run in a freshly forked process each (OMPL seeds its RNG once per process): their figures are measured
inside the child, and the fork round trip (fork, problem build, result pickling, wait) is printed separately,
since the runner pays it outside the trial's clock.

It uses :mod:`towerbench.problem`, :mod:`towerbench.planner`, :mod:`towerbench.kernels` and the engine's fork
helper (:func:`towerbench.experiment.trial.in_fresh_process`); the copy that ran on ``ea922a0`` (before the
restructuring, which moved that helper) carried its own fork helper. Run it on two code states with::

    python -m pytest -m bench tests/bench/test_planner_timing.py -s -q

A quick run: ``TOWERBENCH_TIMING_PLANNERS=bbirrt,ompl_rrt_connect TOWERBENCH_TIMING_REGIONS=2
TOWERBENCH_TIMING_QUERIES=0,1,2 TOWERBENCH_TIMING_SEEDS=1``; ``TOWERBENCH_TIMING_JSON=path`` also writes every
trial's figures there (to compare two runs trial by trial).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest

from towerbench.experiment.trial import in_fresh_process
from towerbench.kernels import warm_up
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem

OWN_PLANNERS = (
    "bbirrt",
    "rrt_star_connect",
    "bas_rrt_star_connect",
    "informed_rrt_star",
    "a_star",
    "bbirrt_cost",
    "bbirrt_no_objective",
    "bbirrt_no_informed",
)
REFERENCE = "ompl_rrt_connect"
REGIONS = (1, 2, 3)
#: Size of each legacy frozen set (``region<N>.json``; hash-checked on load, so it cannot drift).
QUERIES_PER_REGION = 24
SEEDS = 3
TIME_LIMIT_S = 2.0
SPACE = "task"
RUN = 0

T = TypeVar("T")


def _env_list(name: str, default: Sequence[Any], cast: Callable[[str], Any]) -> list[Any]:
    """A comma-separated environment override of ``default``."""
    raw = os.environ.get(name, "").strip()
    return [cast(v.strip()) for v in raw.split(",") if v.strip()] if raw else list(default)


def _trial(planner: str, region: int, query: int, seed: int, world: Any) -> dict[str, Any]:
    """One timed trial, in this process or (``isolate_trials``) in a fresh fork, as the runner runs it."""
    plugin = make_planner(planner)  # default parameters
    budget = Budget(time_limit=TIME_LIMIT_S)

    def solve() -> dict[str, Any]:
        problem = make_problem(region, query, SPACE, world=world)
        rng = np.random.default_rng(np.random.SeedSequence([seed, region, query, RUN]))  # the trial engine's seed
        t0 = time.perf_counter()
        res = plugin.solve(problem, budget, rng)
        wall = time.perf_counter() - t0
        return {
            "status": res.status.value,
            "success": bool(res.success),
            "time_s": float(res.time_s),
            "first_solution_time_s": res.first_solution_time_s,
            "wall_s": wall,
        }

    if not plugin.isolate_trials:
        rec = solve()
        rec["fork_s"] = None
    else:
        t0 = time.perf_counter()
        rec = in_fresh_process(solve)
        rec["fork_s"] = time.perf_counter() - t0 - rec["wall_s"]
    rec.update(planner=planner, region=region, query=query, seed=seed)
    return rec


def _median_ms(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return 1000.0 * statistics.median(vals) if vals else None


def _fmt_ms(v: float | None) -> str:
    return "—" if v is None else f"{v:.1f}"


def _ratio(v: float | None, ref: float | None) -> str:
    return "—" if v is None or not ref else f"{v / ref:.2f}"


def _table(title: str, records: list[dict[str, Any]], planners: Sequence[str]) -> str:
    """Per planner: trials, successes, median total / first-solution / wall ms, ratios to the reference."""
    rows = {}
    for p in planners:
        rs = [r for r in records if r["planner"] == p]
        firsts = [r["first_solution_time_s"] for r in rs]
        rows[p] = (
            len(rs),
            sum(r["success"] for r in rs),
            _median_ms([r["time_s"] for r in rs]),
            _median_ms(firsts),
            _median_ms([r["wall_s"] for r in rs]),
        )
    ref = rows.get(REFERENCE)
    head = (
        f"{'planner':<22}{'trials':>7}{'succ':>6}{'total ms':>10}{'first ms':>10}"
        f"{'tot/ompl':>10}{'1st/ompl':>10}{'wall ms':>9}"
    )
    lines = [title, head, "-" * len(head)]
    for p, (n, ok, tot, first, wall) in rows.items():
        lines.append(
            f"{p:<22}{n:>7}{ok:>6}{_fmt_ms(tot):>10}{_fmt_ms(first):>10}"
            f"{_ratio(tot, ref and ref[2]):>10}{_ratio(first, ref and ref[3]):>10}{_fmt_ms(wall):>9}"
        )
    return "\n".join(lines)


@pytest.mark.bench
@pytest.mark.timeout(3 * 3600)  # ~2000 trials of up to 2 s each: far beyond the suite's per-test limit
def test_planner_timing_side_by_side() -> None:
    """Prints per region and planner: median total and first-solution time, successes, ratio to OMPL."""
    planners = _env_list("TOWERBENCH_TIMING_PLANNERS", (*OWN_PLANNERS, REFERENCE), str)
    regions = _env_list("TOWERBENCH_TIMING_REGIONS", REGIONS, int)
    queries = _env_list("TOWERBENCH_TIMING_QUERIES", range(QUERIES_PER_REGION), int)
    seeds = list(range(int(os.environ.get("TOWERBENCH_TIMING_SEEDS", SEEDS))))

    warm_s = warm_up()  # compile time is never charged to a trial
    worlds = {r: make_problem(r, 0, SPACE).world for r in regions}  # built outside any clock, as the runner does
    records: list[dict[str, Any]] = []
    load0 = os.getloadavg()[0]  # a shared machine: how busy it was is part of the figures
    t_start = time.perf_counter()
    try:
        turn = 0
        for region in regions:
            for query in queries:
                for seed in seeds:
                    # rotate who goes first, so no planner always runs right after the same neighbour
                    k = turn % len(planners)
                    for p in planners[k:] + planners[:k]:
                        records.append(_trial(p, region, query, seed, worlds[region]))
                    turn += 1
            done = [r for r in records if r["region"] == region]
            print(f"region {region}: {len(done)} trials, {time.perf_counter() - t_start:.0f} s", flush=True)
    finally:
        for world in worlds.values():
            world.close()
    elapsed = time.perf_counter() - t_start

    load = os.getloadavg()
    print(
        f"\n\nPlanner timing, {SPACE} space, legacy sets, Budget(time_limit={TIME_LIMIT_S}), default parameters, "
        f"seeds 0..{len(seeds) - 1}, {len(queries)} queries per region\n"
        f"{_dt.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}, {platform.node()}, {os.cpu_count()} CPUs, "
        f"1-min load average {load0:.2f} at the start, {load[0]:.2f} at the end "
        f"(5/15-min {load[1]:.2f}/{load[2]:.2f}); kernels warmed in {warm_s:.1f} s; "
        f"{len(records)} trials in {elapsed:.0f} s\n"
        "total = PlanResult.time_s (solve's clock, before the dense re-check); first = first_solution_time_s "
        "(trials with one); wall = the whole solve() call, re-check included; ratios: median / "
        f"{REFERENCE}'s median in the same run\n"
    )
    for region in regions:
        print(_table(f"region {region}", [r for r in records if r["region"] == region], planners), end="\n\n")
    if len(regions) > 1:
        print(_table(f"regions {', '.join(map(str, regions))}", records, planners), end="\n\n")
    forked = [r for r in records if r["fork_s"] is not None]
    forks = [r["fork_s"] for r in forked]
    if forks:
        print(
            f"fresh process per trial (isolate_trials: {', '.join(sorted({r['planner'] for r in forked}))}): "
            f"fork round trip outside solve() median {_fmt_ms(_median_ms(forks))} ms, "
            f"max {1000 * max(forks):.1f} ms over {len(forks)} trials (not in the figures above)"
        )
    out = os.environ.get("TOWERBENCH_TIMING_JSON")
    if out:
        Path(out).write_text(json.dumps(records, indent=1) + "\n")
        print(f"trials written to {out}")

    expected = len(planners) * len(regions) * len(queries) * len(seeds)
    assert len(records) == expected
    crashed = [r for r in records if r["status"] == "crash"]
    assert not crashed, crashed[:3]
