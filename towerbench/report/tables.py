"""The leaderboard's rows and text: one row per (region, variant), rendered as Markdown and CSV.

A row summarises the trials of one :class:`~towerbench.experiment.settings.PlannerSetting` (a planner in one space
under one configuration). Its ``label`` is the planner's name, followed by what differs (``bbirrt
[refine_iterations=0]``) where the planner appears in more than one configuration in the same table; the
Algorithm column carries the same suffix. Rank tests compare each row with the reference planner's row of
the same region and space (:func:`reference_for`).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from towerbench import stats
from towerbench.experiment.config import NAMED_QUERIES
from towerbench.experiment.settings import PlannerSetting, setting_suffixes
from towerbench.report import budgets, paper
from towerbench.report.data import (
    Groups,
    Record,
    group_named,
    successful_costs,
)

log = logging.getLogger(__name__)

NA = "n/a"
DASH = "—"


# --------------------------------------------------------------------------- rows
def _by_query(trials: Sequence[Record], values: Sequence[float | None]) -> dict[Any, list[float | None]]:
    out: dict[Any, list[float | None]] = {}
    for t, v in zip(trials, values, strict=True):
        out.setdefault(budgets.query_key(t), []).append(v)
    return out


def time_by_query(trials: Sequence[Record]) -> dict[Any, list[float | None]]:
    """Total planning times of all trials, per query."""
    return _by_query(trials, [t["time_s"] for t in trials])


def cost_by_query(trials: Sequence[Record]) -> dict[Any, list[float | None]]:
    """Tool-tip costs (cm) of the successful trials, per query (failures are None, so they drop out)."""
    return _by_query(trials, [t["cost_cm"] if t["executable"] else None for t in trials])


def summarize(
    region: int,
    variant: PlannerSetting,
    trials: Sequence[Record],
    reference: Sequence[Record] | None,
    n_boot: int = stats.N_BOOTSTRAP,
    seed: int = stats.BOOTSTRAP_SEED,
    suffix: str = "",
) -> Record:
    """One leaderboard row (raw numbers; NaN where undefined).

    Per query, then across queries: the SD columns are within-query (pooled) SDs, the CIs a query-stratified
    bootstrap, and the comparisons with the reference Wilcoxon signed-rank tests on per-query medians. The
    p-values here are uncorrected; :func:`region_rows` adds the Holm-corrected ones and the verdicts.

    Args:
        region: Region id (selects the paper's row).
        variant: The row's planner, space and configuration.
        trials: This variant's trials in this region.
        reference: The reference planner's trials in the same region and space (None if absent); the
            paired tests compare against them. Ignored for the reference planner's own rows.
        n_boot: Bootstrap resamples.
        seed: Seed of each bootstrap interval's fresh generator.
        suffix: What distinguishes this variant from the planner's others in the table (``""`` if none).
    """
    planner = variant.planner
    times = [t["time_s"] for t in trials]
    costs = successful_costs(trials)
    t_q, c_q = time_by_query(trials), cost_by_query(trials)
    n_success = sum(bool(t["executable"]) for t in trials)
    n_geometric = sum(bool(t["geometric_success"]) for t in trials)
    time_ci = stats.stratified_bootstrap_ci(t_q, np.random.default_rng(seed), n_boot)
    cost_ci = stats.stratified_bootstrap_ci(c_q, np.random.default_rng(seed), n_boot)
    is_ref = planner == paper.REFERENCE_PLANNER
    none = stats.PairedTest(0, math.nan, math.nan)
    if is_ref or reference is None:
        t_test = c_test = none
    else:
        t_test = stats.wilcoxon_paired(stats.per_query_medians(t_q), stats.per_query_medians(time_by_query(reference)))
        c_test = stats.wilcoxon_paired(stats.per_query_medians(c_q), stats.per_query_medians(cost_by_query(reference)))
    pr = paper.paper_row(planner, region)
    return {
        **execution_summary(trials),
        "region": int(region),
        "algorithm": paper.display_name(planner) + suffix,
        "planner": planner,
        "label": planner + suffix,
        "settings": json.loads(variant.config),
        "space": variant.space,
        "trials": len(trials),
        "queries": len(t_q),
        "successes": n_success,
        "time_mean_s": stats.mean(times),
        "time_sd_s": stats.sample_sd(times),
        "time_sd_within_s": stats.within_query_sd(t_q),
        "cost_mean_cm": stats.mean(costs),
        "cost_sd_cm": stats.sample_sd(costs),
        "cost_sd_within_cm": stats.within_query_sd(c_q),
        "success_pct": 100.0 * n_success / len(trials) if trials else math.nan,
        "geometric_success_pct": 100.0 * n_geometric / len(trials) if trials else math.nan,
        "time_median_s": stats.median(times),
        "time_query_median_s": stats.median(list(stats.per_query_medians(t_q).values())),
        "first_solution_mean_s": stats.mean([t["first_solution_time_s"] for t in trials]),
        "first_solution_median_s": budgets.first_solution_median(trials),
        "min_manipulability_mean": stats.mean([t["min_manipulability"] for t in trials]),
        "collision_checks_mean": stats.mean([t["collision_checks"] for t in trials]),
        "time_ci_low_s": time_ci[0],
        "time_ci_high_s": time_ci[1],
        "cost_ci_low_cm": cost_ci[0],
        "cost_ci_high_cm": cost_ci[1],
        "is_reference": is_ref,
        "time_pairs": t_test.n_pairs,
        "time_shift_s": t_test.shift,
        "p_time_raw": t_test.p,
        "cost_pairs": c_test.n_pairs,
        "cost_shift_cm": c_test.shift,
        "p_cost_raw": c_test.p,
        # filled by region_rows (Holm over the table's comparisons); the raw p where a row stands alone
        "p_time_vs_reference": t_test.p,
        "p_cost_vs_reference": c_test.p,
        "time_vs_reference": "",
        "cost_vs_reference": "",
        "paper_time_s": pr.time_s if pr else math.nan,
        "paper_time_sd_s": pr.time_sd_s if pr else math.nan,
        "paper_cost": pr.cost if pr else math.nan,
        "paper_cost_sd": pr.cost_sd if pr else math.nan,
        "paper_success_pct": pr.success_pct if pr else math.nan,
    }


def correct_comparisons(rows: Sequence[Record], reference: str = paper.REFERENCE_PLANNER) -> None:
    """Holm-correct every comparison in one table (time and cost of every row) and word the verdicts, in place.

    ``p_time_vs_reference`` / ``p_cost_vs_reference`` become the Holm-adjusted p-values (the raw ones stay in
    ``p_time_raw`` / ``p_cost_raw``); ``time_vs_reference`` / ``cost_vs_reference`` say who is better.
    """
    tests = [(r, kind) for r in rows for kind in ("time", "cost")]
    adjusted = stats.holm([r[f"p_{kind}_raw"] for r, kind in tests])
    for (r, kind), p_adj in zip(tests, adjusted, strict=True):
        r[f"p_{kind}_vs_reference"] = p_adj
        if r["is_reference"]:
            r[f"{kind}_vs_reference"] = DASH
        else:
            test = stats.PairedTest(r[f"{kind}_pairs"], r[f"{kind}_shift_{'s' if kind == 'time' else 'cm'}"], math.nan)
            r[f"{kind}_vs_reference"] = stats.verdict(test, p_adj, reference)


def execution_summary(trials: Sequence[Record]) -> Record:
    """Simulated-execution figures of trials run with ``execute=true`` (NaN when none was).

    ``execution_pct`` is the share of *all* such trials whose path was planned and then executed without
    contact, singularity or tracking failure (a planning failure is an execution failure, as in the
    paper's Table 6); ``execution_reasons`` counts the outcomes of the executed paths.
    """
    runs = [t for t in trials if t.get("execute")]
    reasons: dict[str, int] = {}
    for t in runs:
        if t.get("execution_reason") is not None:
            reasons[t["execution_reason"]] = reasons.get(t["execution_reason"], 0) + 1
    return {
        "execution_trials": len(runs),
        "execution_pct": 100.0 * sum(bool(t.get("executed")) for t in runs) / len(runs) if runs else math.nan,
        "execution_reasons": dict(sorted(reasons.items())),
    }


def reference_for(variant: PlannerSetting, groups: Groups) -> PlannerSetting | None:
    """The reference planner's variant ``variant`` is rank-tested against, in the same table and space.

    With one reference variant in the space, that one. With several (a sweep of the reference planner),
    the one run under the same budget settings (:meth:`PlannerSetting.budget`) if exactly one is; otherwise
    none, and the row's p-values are undefined rather than against an arbitrary setting.
    """
    refs = [v for v in groups if v.planner == paper.REFERENCE_PLANNER and v.space == variant.space]
    if len(refs) > 1:
        refs = [v for v in refs if v.budget() == variant.budget()]
    if len(refs) == 1:
        return refs[0]
    if refs and variant.planner != paper.REFERENCE_PLANNER:
        log.warning(
            "%s (%s): %d candidate reference rows; p-values left undefined", variant.planner, variant.space, len(refs)
        )
    return None


def region_rows(
    region: int,
    groups: Groups,
    n_boot: int = stats.N_BOOTSTRAP,
    seed: int = stats.BOOTSTRAP_SEED,
) -> list[Record]:
    """Rows of one region, in leaderboard order (the order of ``groups``)."""
    suffixes = setting_suffixes(groups)
    rows = []
    for variant, trials in groups.items():
        ref = reference_for(variant, groups)
        ref_trials = None if ref is None else groups[ref]
        rows.append(summarize(region, variant, trials, ref_trials, n_boot, seed, suffixes[variant]))
    correct_comparisons(rows)
    return rows


def named_rows(records: Sequence[Record], n_boot: int = stats.N_BOOTSTRAP) -> list[Record]:
    """Rows of the named-query runs (``query_file=named``: the paper's Tests A/B), one per (query, variant).

    Variants are labelled by what differs across all named runs, so one setting has one label in both
    tests.
    """
    by_query = group_named(records, NAMED_QUERIES)
    suffixes = setting_suffixes(v for groups in by_query.values() for v in groups)
    rows = []
    for qname, groups in by_query.items():
        for variant, trials in groups.items():
            row = summarize(int(trials[0]["region"]), variant, trials, None, n_boot, suffix=suffixes[variant])
            row["query_name"] = qname
            paper_name = paper.display_name(variant.planner).replace(" (stand-in)", "")
            row["paper_t6"] = paper.PAPER_TABLE6.get(paper_name) if qname == "test_a" else None
            row.update(waypoint_execution_summary(trials))
            rows.append(row)
    return rows


def waypoint_execution_summary(trials: Sequence[Record]) -> Record:
    """:func:`execution_summary` of the joint-waypoint execution mode (``executed_waypoints``).

    Over the ``execute=true`` trials recorded with the waypoint mode (records from before it lack the field);
    NaN when there are none. A planning failure counts as an execution failure.
    """
    runs = [t for t in trials if t.get("execute") and "executed_waypoints" in t]
    reasons: dict[str, int] = {}
    for t in runs:
        if t.get("execution_reason_waypoints") is not None:
            key = t["execution_reason_waypoints"]
            reasons[key] = reasons.get(key, 0) + 1
    return {
        "execution_waypoints_trials": len(runs),
        "execution_waypoints_pct": 100.0 * sum(bool(t["executed_waypoints"]) for t in runs) / len(runs)
        if runs
        else math.nan,
        "execution_reasons_waypoints": dict(sorted(reasons.items())),
    }


# --------------------------------------------------------------------------- cell formats
def fmt(spec: str) -> Callable[[Any], str]:
    def f(v: Any) -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return NA
        return format(v, spec)

    return f


def _ci(lo_key: str, hi_key: str, spec: str) -> Callable[[Record], str]:
    def f(row: Record) -> str:
        lo, hi = row[lo_key], row[hi_key]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return NA
        return f"[{lo:{spec}}, {hi:{spec}}]"

    return f


def _col(key: str, spec: str) -> Callable[[Record], str]:
    format_value = fmt(spec)
    return lambda row: format_value(row[key])


def table6_cells(row: paper.PaperTestARow) -> list[str]:
    """The paper's Table 6 numbers of one algorithm: time, cost, planning and execution success."""
    ex = NA if row.execution_pct is None else f"{row.execution_pct:.0f}"
    return [f"{row.time_s:.2f}", f"{row.cost:.2f}", f"{row.success_pct:.0f}", ex]


#: Markdown columns: (header, cell renderer). The first six are the paper's Tables 2–4 (SDs within a query).
MD_COLUMNS: tuple[tuple[str, Callable[[Record], str]], ...] = (
    ("Algorithm", lambda r: r["algorithm"]),
    ("Time (s)", _col("time_mean_s", ".3f")),
    ("SD (s)", _col("time_sd_within_s", ".3f")),
    ("Cost (cm)", _col("cost_mean_cm", ".2f")),
    ("SD", _col("cost_sd_within_cm", ".2f")),
    ("SR (%)", _col("success_pct", ".1f")),
    ("Geometric SR (%)", _col("geometric_success_pct", ".1f")),
    ("Trials", _col("trials", "d")),
    ("Queries", _col("queries", "d")),
    ("Overall SD (s)", _col("time_sd_s", ".3f")),
    ("Median time (s)", _col("time_query_median_s", ".3f")),
    ("First solution, median (s)", _col("first_solution_median_s", ".3f")),
    ("Min manipulability", _col("min_manipulability_mean", ".4g")),
    ("Collision checks", _col("collision_checks_mean", ".0f")),
    ("Execution (%)", _col("execution_pct", ".0f")),
    ("Time 95 % CI (s)", _ci("time_ci_low_s", "time_ci_high_s", ".3f")),
    ("Cost 95 % CI (cm)", _ci("cost_ci_low_cm", "cost_ci_high_cm", ".2f")),
    ("Time vs BBI", lambda r: r["time_vs_reference"] or NA),
    ("Cost vs BBI", lambda r: r["cost_vs_reference"] or NA),
    ("Paper time (s) †", _col("paper_time_s", ".2f")),
    ("Paper SD (s) †", _col("paper_time_sd_s", ".2f")),
    ("Paper cost †", _col("paper_cost", ".2f")),
    ("Paper cost SD †", _col("paper_cost_sd", ".2f")),
    ("Paper SR (%) †", _col("paper_success_pct", ".0f")),
    ("Planner", lambda r: f"`{r['label']}`"),
    ("Space", lambda r: r["space"]),
)

#: CSV columns (raw numbers, empty where undefined); ``algorithm`` carries the variant's suffix.
#: ``p_*_vs_reference`` are Holm-adjusted over the table's comparisons, ``p_*_raw`` uncorrected.
CSV_COLUMNS: tuple[str, ...] = (
    "region",
    "table",
    "tower_variant",
    "algorithm",
    "planner",
    "space",
    "trials",
    "queries",
    "successes",
    "time_mean_s",
    "time_sd_s",
    "time_sd_within_s",
    "cost_mean_cm",
    "cost_sd_cm",
    "cost_sd_within_cm",
    "success_pct",
    "geometric_success_pct",
    "time_median_s",
    "time_query_median_s",
    "first_solution_mean_s",
    "first_solution_median_s",
    "min_manipulability_mean",
    "collision_checks_mean",
    "execution_pct",
    "time_ci_low_s",
    "time_ci_high_s",
    "cost_ci_low_cm",
    "cost_ci_high_cm",
    "time_pairs",
    "time_shift_s",
    "p_time_raw",
    "p_time_vs_reference",
    "time_vs_reference",
    "cost_pairs",
    "cost_shift_cm",
    "p_cost_raw",
    "p_cost_vs_reference",
    "cost_vs_reference",
    "paper_time_s",
    "paper_time_sd_s",
    "paper_cost",
    "paper_cost_sd",
    "paper_success_pct",
)


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""  # repr: shortest round-trip form, deterministic
    return str(v)


def render_csv(rows: Sequence[Record]) -> str:
    """CSV text of ``rows`` (header + one line per row, ``\\n`` line ends)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for row in rows:
        w.writerow([_csv_value(row.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def markdown_table(rows: Sequence[Record]) -> str:
    """The Markdown table of ``rows`` (no surrounding text)."""
    lines = ["| " + " | ".join(h for h, _ in MD_COLUMNS) + " |"]
    lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(MD_COLUMNS))) + "|")
    for row in rows:
        lines.append("| " + " | ".join(f(row).replace("|", "\\|") for _, f in MD_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- matched budgets
