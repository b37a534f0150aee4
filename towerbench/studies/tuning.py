"""Measured defaults, chosen on the tuning split only: ``towerbench tune``.

The RRT*-Connect family (``bbirrt``, ``bas_rrt_star_connect``, ``rrt_star_connect``, ``learned``) shares two
defaults that were chosen by measurement, not taken from the paper: the stop rule ``refine_iterations``
(informed iterations after the trees connect) and ``objective_k`` (how many nearest nodes the
multi-constraint objective O(x) ranks). This module re-chooses them on the **tuning** split of the screened
query sets (``assets/queries/region<N>.tuning.json``), never on the test split the leaderboard reports:

1. one parameter at a time, every candidate value (:data:`CANDIDATES`) runs ``bbirrt`` through the trial
   engine (:class:`~towerbench.experiment.runner.TrialRunner`, so records carry ``split=tuning`` and their
   identities) on every tuning query of regions 1–3, ``seeds`` runs each, the other parameters at their
   defaults;
2. per setting: executable success over all trials; the **relative cost** — per query, the median path
   length of the successful trials over the oracle path's length (``detour_ratio`` × the straight distance,
   from the query file: a planner-independent reference) — as the median over queries; and the median over
   queries of the per-query median planning time;
3. the rule (:func:`choose`): the settings within one trial of the best executable success; of those, the
   ones whose relative cost is within :data:`COST_TOLERANCE` of the lowest; of those, the fastest, where
   median times within :data:`TIME_TOLERANCE` of it are tied and the current default wins a tie.

It writes the per-setting table between the ``<!-- tuning:begin -->`` / ``<!-- tuning:end -->`` markers of
``docs/planners.md`` with the chosen values; the code's defaults are then set to them by hand (the table
says whether they match).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.errors import ConfigError

#: Candidate values per tuned parameter (the current default is always among them).
CANDIDATES: dict[str, tuple[Any, ...]] = {
    "refine_iterations": (0, 5, 10, 20, 40, 80),
    "objective_k": (3, 10, 30),
}
#: Relative costs within this fraction of the lowest count as tied (then the fastest setting wins).
COST_TOLERANCE = 0.02
#: Median times within this fraction of the fastest count as tied (then the current default is kept).
TIME_TOLERANCE = 0.25
#: The planner whose defaults are tuned (the family shares them).
TUNED_PLANNER = "bbirrt"
BEGIN, END = "<!-- tuning:begin -->", "<!-- tuning:end -->"


@dataclass(frozen=True)
class SettingScore:
    """The tuning figures of one setting (one parameter at one value, the rest at their defaults)."""

    param: str
    value: Any
    trials: int
    success: float
    relative_cost: float
    time_median_s: float
    queries: int


def _median(xs: Sequence[float]) -> float:
    xs = [x for x in xs if math.isfinite(x)]
    return float(np.median(xs)) if xs else math.nan


def score(param: str, value: Any, records: Sequence[Mapping[str, Any]], oracle_cm: Mapping[Any, float]) -> SettingScore:
    """The figures of one setting from its trial records.

    Args:
        param: Tuned parameter.
        value: Its value in these trials.
        records: The setting's trial records (all regions).
        oracle_cm: Oracle path length (cm) per ``(region, query)``.
    """
    costs: dict[Any, list[float]] = defaultdict(list)
    times: dict[Any, list[float]] = defaultdict(list)
    for r in records:
        key = (r["region"], r["query"])
        times[key].append(float(r["time_s"]))
        if r["executable"] and r.get("cost_cm") is not None:
            costs[key].append(float(r["cost_cm"]) / oracle_cm[key])
    n = len(records)
    return SettingScore(
        param=param,
        value=value,
        trials=n,
        success=sum(bool(r["executable"]) for r in records) / n if n else math.nan,
        relative_cost=_median([_median(v) for v in costs.values()]),
        time_median_s=_median([_median(v) for v in times.values()]),
        queries=len(times),
    )


def choose(scores: Sequence[SettingScore], default: Any = None) -> SettingScore:
    """The chosen setting: within one trial of the best success, cost within the tolerance, then the fastest.

    Median times within :data:`TIME_TOLERANCE` of the fastest count as tied (on a loaded 2-core machine the
    same setting measured twice differed by a third); among tied settings the current ``default`` is kept,
    so a default changes only on clear evidence.

    Raises:
        ConfigError: No scores.
    """
    if not scores:
        raise ConfigError("tune: no settings were measured")
    best_sr = max(s.success for s in scores)
    slack = 1.0 / max(s.trials for s in scores)
    ok = [s for s in scores if s.success >= best_sr - slack - 1e-12]
    finite = [s.relative_cost for s in ok if math.isfinite(s.relative_cost)]
    if finite:
        low = min(finite)
        ok = [s for s in ok if math.isfinite(s.relative_cost) and s.relative_cost <= low * (1 + COST_TOLERANCE)]
    fastest = min(s.time_median_s for s in ok)
    tied = [s for s in ok if s.time_median_s <= fastest * (1 + TIME_TOLERANCE)]
    for s in tied:
        if default is not None and s.value == default:
            return s
    return min(tied, key=lambda s: (s.time_median_s, s.relative_cost))


def oracle_lengths_cm(regions: Sequence[int], split: str = "tuning") -> dict[tuple[int, int], float]:
    """Oracle path length (cm) of every query of ``split``: ``detour_ratio`` × the straight tool-tip distance."""
    from towerbench.queries.model import load_split

    out = {}
    for region in regions:
        for q in load_split(region, split):
            if not q.difficulty:
                raise ConfigError(f"tune: query {q.name!r} has no difficulty label (not a screened set)")
            straight = float(np.linalg.norm(np.asarray(q.goal_position) - np.asarray(q.start_position)))
            out[(region, q.id)] = 100.0 * straight * float(q.difficulty["detour_ratio"])
    return out


def run_setting(
    param: str, value: Any, regions: Sequence[int], seeds: int, time_limit: float, out_dir: Path
) -> list[dict[str, Any]]:
    """Run ``bbirrt`` with ``param=value`` on the tuning split of ``regions`` (resumable: the trial engine)."""
    from towerbench.experiment.config import validate
    from towerbench.experiment.runner import TrialRunner

    records: list[dict[str, Any]] = []
    for region in regions:
        spec = validate(
            {
                "planner": {"name": TUNED_PLANNER, "params": {param: value}},
                "region": region,
                "split": "tuning",
                "runs": seeds,
                "time_limit": time_limit,
                "record": False,
                "progress": False,
            }
        )
        records += TrialRunner(spec, out_dir / f"{param}={value}" / f"region{region}").run()
    return records


def render_table(
    scores: Sequence[SettingScore], chosen: Mapping[str, SettingScore], defaults: Mapping[str, Any]
) -> str:
    """The Markdown block written into ``docs/planners.md`` (between the markers)."""
    lines = [
        BEGIN,
        "<!-- generated by `towerbench tune`; do not edit by hand -->",
        "",
        "| parameter | value | trials | queries | executable SR (%) | relative cost (median) | median time (ms) | |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in scores:
        mark = []
        if s is chosen[s.param]:
            mark.append("**chosen**")
        if s.value == defaults.get(s.param):
            mark.append("current default")
        lines.append(
            f"| `{s.param}` | {s.value} | {s.trials} | {s.queries} | {100 * s.success:.1f} | "
            f"{s.relative_cost:.3f} | {1000 * s.time_median_s:.1f} | {', '.join(mark)} |"
        )
    lines += [""]
    for param, s in chosen.items():
        same = "matches" if s.value == defaults.get(param) else "differs from"
        lines.append(f"- `{param}`: chosen {s.value}, which {same} the code's default ({defaults.get(param)}).")
    lines += ["", END]
    return "\n".join(lines)


def write_doc(doc: Path, block: str) -> None:
    """Replace the marked block of ``doc`` (append it where the markers are missing)."""
    text = doc.read_text(encoding="utf-8") if doc.exists() else ""
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    new = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip("\n") + "\n\n" + block
    doc.write_text(new.rstrip("\n") + "\n", encoding="utf-8")


def tune(
    regions: Sequence[int] = (1, 2, 3),
    seeds: int = 3,
    time_limit: float = 2.0,
    out_dir: str | Path = "tuning_results",
    params: Sequence[str] | None = None,
) -> tuple[list[SettingScore], dict[str, SettingScore]]:
    """Measure every candidate setting on the tuning split and choose (:func:`choose`) per parameter."""
    from towerbench.planner import get_planner_class

    names = list(CANDIDATES if params is None else params)
    unknown = [p for p in names if p not in CANDIDATES]
    if unknown:
        raise ConfigError(f"tune: cannot tune {unknown}; tunable: {sorted(CANDIDATES)}")
    oracle = oracle_lengths_cm(regions)
    defaults = dict(get_planner_class(TUNED_PLANNER)().params)
    scores: list[SettingScore] = []
    chosen: dict[str, SettingScore] = {}
    for param in names:
        mine = [
            score(param, v, run_setting(param, v, regions, seeds, time_limit, Path(out_dir)), oracle)
            for v in CANDIDATES[param]
        ]
        scores += mine
        chosen[param] = choose(mine, defaults.get(param))
    return scores, chosen


#: The keys of ``towerbench tune`` and their defaults (``params``: one name or a list; null = all tunable).
TUNE_ARGS: dict[str, Any] = {
    "seeds": 3,
    "time_limit": 2.0,
    "out": "tuning_results",
    "doc": "docs/planners.md",
    "params": None,
    "regions": [1, 2, 3],
}


def tune_main(argv: Sequence[str]) -> int:
    """``towerbench tune [key=value ...]`` (keys: :data:`TUNE_ARGS`; ``doc=null``: print the table only).

    Raises:
        ConfigError: A bad key or value (the CLI prints it and exits 2).
    """
    from towerbench.args import parse_overrides
    from towerbench.planner import get_planner_class

    o = parse_overrides(argv, TUNE_ARGS, command="tune", nullable=("doc",))
    if o["seeds"] < 1:
        raise ConfigError(f"tune: seeds must be an integer >= 1, got {o['seeds']!r}")
    if not o["time_limit"] > 0:
        raise ConfigError(f"tune: time_limit must be > 0 seconds, got {o['time_limit']!r}")
    params = o["params"]
    if isinstance(params, str):
        params = [params]
    if params is not None and not (isinstance(params, list) and all(isinstance(p, str) for p in params)):
        raise ConfigError(f"tune: params must be a parameter name or a list of them, got {params!r}")
    regions = o["regions"]
    if not regions or not all(isinstance(r, int) and not isinstance(r, bool) for r in regions):
        raise ConfigError(f"tune: regions must be a non-empty list of region ids, e.g. [1,2,3], got {regions!r}")
    scores, chosen = tune(
        regions=[int(r) for r in regions],
        seeds=o["seeds"],
        time_limit=float(o["time_limit"]),
        out_dir=o["out"],
        params=params,
    )
    defaults = dict(get_planner_class(TUNED_PLANNER)().params)
    block = render_table(scores, chosen, defaults)
    if o["doc"]:
        write_doc(Path(o["doc"]), block)
    print(block)
    return 0
