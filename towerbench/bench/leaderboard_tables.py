"""The leaderboard's rows and text: one row per (region, variant), rendered as Markdown and CSV.

A row summarises the trials of one :class:`~towerbench.bench.variants.Variant` (a planner in one space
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
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.bench import budgets, claims, paper, stats
from towerbench.bench.config import NAMED_QUERIES
from towerbench.bench.leaderboard_data import (
    RESULTS_NAME,
    Groups,
    LoadedResults,
    Record,
    group_named,
    group_trials,
    successful_costs,
)
from towerbench.bench.variants import Variant, variant_suffixes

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
    return _by_query(trials, [t["cost_cm"] if t["success"] else None for t in trials])


def summarize(
    region: int,
    variant: Variant,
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
    n_success = sum(bool(t["success"]) for t in trials)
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


def reference_for(variant: Variant, groups: Groups) -> Variant | None:
    """The reference planner's variant ``variant`` is rank-tested against, in the same table and space.

    With one reference variant in the space, that one. With several (a sweep of the reference planner),
    the one run under the same budget settings (:meth:`Variant.budget`) if exactly one is; otherwise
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
    suffixes = variant_suffixes(groups)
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
    suffixes = variant_suffixes(v for groups in by_query.values() for v in groups)
    rows = []
    for qname, groups in by_query.items():
        for variant, trials in groups.items():
            row = summarize(int(trials[0]["region"]), variant, trials, None, n_boot, suffix=suffixes[variant])
            row["query_name"] = qname
            paper_name = paper.display_name(variant.planner).replace(" (stand-in)", "")
            row["paper_t6"] = paper.PAPER_TABLE6.get(paper_name) if qname == "test_a" else None
            rows.append(row)
    return rows


# --------------------------------------------------------------------------- cell formats
def _fmt(spec: str) -> Callable[[Any], str]:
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
    fmt = _fmt(spec)
    return lambda row: fmt(row[key])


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
        w.writerow([_csv_value(row[c]) for c in CSV_COLUMNS])
    return buf.getvalue()


def markdown_table(rows: Sequence[Record]) -> str:
    """The Markdown table of ``rows`` (no surrounding text)."""
    lines = ["| " + " | ".join(h for h, _ in MD_COLUMNS) + " |"]
    lines.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(MD_COLUMNS))) + "|")
    for row in rows:
        lines.append("| " + " | ".join(f(row).replace("|", "\\|") for _, f in MD_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- matched budgets
def budget_rows(groups: Groups, budget_values: Sequence[float] = budgets.DEFAULT_BUDGETS) -> list[Record]:
    """One matched-budget row per variant of a table: first-solution median and a cell per budget."""
    suffixes = variant_suffixes(groups)
    out = []
    for variant, trials in groups.items():
        out.append(
            {
                "algorithm": paper.display_name(variant.planner) + suffixes[variant],
                "planner": variant.planner,
                "label": variant.planner + suffixes[variant],
                "space": variant.space,
                "trials": len(trials),
                "queries": len({budgets.query_key(t) for t in trials}),
                "first_solution_median_s": budgets.first_solution_median(trials),
                "cells": [budgets.budget_cell(trials, b) for b in budget_values],
                "reading": budgets.reading(variant.planner),
            }
        )
    return out


def _budget_label(b: float) -> str:
    return f"{b * 1000:g} ms" if b < 1.0 else f"{b:g} s"


def _sr_cell(c: budgets.BudgetCell) -> str:
    if c.covered == 0:
        return NA
    return f"{c.success_pct:.0f}" + ("" if c.covered == c.trials else f" ({c.covered}/{c.trials} cover)")


def _cost_cell(c: budgets.BudgetCell, queries: int) -> str:
    if not math.isfinite(c.cost):
        return NA
    return f"{c.cost:.2f}" + ("" if c.cost_queries == queries else f" ({c.cost_queries}/{queries} q)")


def render_budget_markdown(rows: Sequence[Record], budget_values: Sequence[float]) -> list[str]:
    """Markdown lines of the matched-budget table of one region (:func:`budget_rows`) and its caption."""
    if not rows:
        return []
    head = ["Algorithm", "Trials", "First solution, median (s)"]
    for b in budget_values:
        head += [f"SR @ {_budget_label(b)} (%)", f"Cost @ {_budget_label(b)}"]
    head += ["Read off curve", "Planner", "Space"]
    out = ["## Matched budgets (anytime comparison)", "", "| " + " | ".join(head) + " |"]
    out.append("|---|" + "|".join("---:" for _ in head[1:-3]) + "|---|---|---|")
    for r in rows:
        cells = [r["algorithm"], str(r["trials"]), _fmt(".3f")(r["first_solution_median_s"])]
        for c in r["cells"]:
            cells += [_sr_cell(c), _cost_cell(c, r["queries"])]
        cells += ["yes" if r["reading"].read_off else "no ‡", f"`{r['label']}`", r["space"]]
        out.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    read_off = sorted({r["planner"] for r in rows if r["reading"].read_off}, key=paper.planner_sort_key)
    separate = [r for r in rows if not r["reading"].read_off]
    out += [
        "",
        "Every planner read at the same wall-clock budgets. SR @ b: trials whose returned path passed the dense "
        "re-check and whose first solution came by b, over the trials that cover b (a trial without a solution "
        "by b is a failure, never dropped; a trial that timed out before b under a shorter time limit does not "
        "cover b, shown as (covering/all)). Cost @ b: the best cost on the trial's progress curve by b (the "
        "planner's path length in its planning space: cm of tool-tip travel in task space, rad in joint space), "
        "median over queries of the per-query median over the trials solved by b; (k/n q): queries with a "
        "solution by b. First solution: median over queries of per-query medians (successful trials).",
        "",
        "Read off curve: every budget comes from one run per trial, which equals a separate run with that "
        "budget because the planner never plans with the budget's value (it only polls the deadline) and its "
        "progress curve records each improvement when it is found. Read off here: "
        + (", ".join(f"`{p}`" for p in read_off) or "none")
        + ".",
    ]
    if separate:
        out += ["", "‡ would need a separate run per budget (the curve is only a lower bound on what it had):"]
        seen = set()
        for r in separate:
            if r["planner"] not in seen:
                seen.add(r["planner"])
                out.append(f"- `{r['planner']}`: {r['reading'].reason}.")
    out.append("")
    return out


# --------------------------------------------------------------------------- files
def render_named_table(rows: Sequence[Record]) -> list[str]:
    """Markdown of :func:`named_rows` next to the paper's Table 6 (Test A)."""
    if not rows:
        return []
    out = [
        "## Tests A and B (Region 1, named queries), measured, with simulated execution",
        "",
        "| Query | Algorithm | Trials | Time (s) | Cost (cm) | SR (%) | Execution success (%) | Outcomes "
        "| Paper time (s) † | Paper cost † | Paper SR (%) † | Paper execution (%) † | Planner |",
        "|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        paper_cells = [NA] * 4 if r["paper_t6"] is None else table6_cells(r["paper_t6"])
        outcomes = ", ".join(f"{k} {v}" for k, v in r["execution_reasons"].items()) or NA
        cells = [
            r["query_name"],
            r["algorithm"],
            str(r["trials"]),
            _fmt(".3f")(r["time_mean_s"]),
            _fmt(".2f")(r["cost_mean_cm"]),
            _fmt(".0f")(r["success_pct"]),
            _fmt(".0f")(r["execution_pct"]),
            outcomes,
            *paper_cells,
            f"`{r['label']}`",
        ]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    out += [
        "",
        "Execution success: trials whose planned path, time-parameterised with TOPP-RA and executed with "
        "PyBullet position control, ran without contact, near-singular configuration (manipulability "
        "< 0.05 C_MAX) or tracking error > 0.02 rad, over all trials (a planning failure counts as an "
        "execution failure). Outcomes: of the executed paths.",
        "",
    ]
    return out


def _dict_line(d: dict[str, Any]) -> str:
    return ", ".join(f"{k}={d[k]}" for k in sorted(d)) or "(none recorded)"


def provenance_lines(records: Sequence[Record], loaded: LoadedResults, command: str) -> list[str]:
    """Markdown bullet lines: trials, machines, versions, inputs, command — all from the records."""
    hosts = sorted({json.dumps(r["host"], sort_keys=True, default=str) for r in records})
    versions: dict[str, set[str]] = defaultdict(set)
    for r in records:
        for k, v in r["versions"].items():
            versions[k].add(str(v))
    n_planners = len({r["planner"] for r in records})
    lines = [
        f"- Trials: {len(records)} ({n_planners} planner{'' if n_planners == 1 else 's'}; "
        "deduplicated by trial identity)",
        f"- Inputs: {len(loaded.files)} `{RESULTS_NAME}` files, {loaded.n_lines} lines, "
        f"{loaded.n_invalid} invalid lines skipped, {loaded.n_duplicates} duplicates dropped; "
        f"sha256 `{loaded.digest}`",
    ]
    for h in hosts:
        lines.append(f"- Machine: {_dict_line(json.loads(h))}")
    ver = {k: " / ".join(sorted(v)) for k, v in versions.items()}
    lines.append(f"- Versions: {_dict_line(ver)}")
    lines.append(f"- Command: `{command}`")
    return lines


def _params_lines(records: Sequence[Record]) -> list[str]:
    seen: dict[str, set[str]] = defaultdict(set)
    for r in records:
        seen[r["planner"]].add(json.dumps(r["planner_params"], sort_keys=True, default=str))
    out = []
    for planner in sorted(seen, key=paper.planner_sort_key):
        for p in sorted(seen[planner]):
            out.append(f"- `{planner}`: `{p}`")
    return out


def render_region_markdown(
    region: int,
    rows: Sequence[Record],
    records: Sequence[Record],
    loaded: LoadedResults,
    command: str,
    n_boot: int = stats.N_BOOTSTRAP,
    budget_values: Sequence[float] = budgets.DEFAULT_BUDGETS,
) -> str:
    """The ``region<r>.md`` file: title, provenance, table, footnotes, matched budgets, planner parameters."""
    parts = [
        f"# Region {region}: measured planning results",
        "",
        "<!-- generated by `towerbench leaderboard`; do not edit by hand -->",
        "",
        *provenance_lines(records, loaded, command),
        "",
        markdown_table(rows),
        "Per query, then across queries: a row's trials are queries × seeds, so the SD columns are the "
        "pooled within-query SDs (a planner's run-to-run spread on one problem, what the paper's SD over 50 "
        "runs of one scenario measures); Overall SD also mixes in the differences between queries. Time: mean "
        "total planning time over all trials; it ends at each planner's own stop rule, so compare planners at "
        "matched budgets (below). Cost: mean tool-tip path length (cm) over successful trials (failures are in "
        "SR and in the matched-budget table). Median time: median over queries of the per-query medians. "
        "Min manipulability: mean of per-trial minima along the path. 95 % CI: query-stratified percentile "
        f"bootstrap of the mean (resample queries, then trials within each; {n_boot} resamples, a fresh "
        f"`numpy.random.default_rng({stats.BOOTSTRAP_SEED})` per interval). vs BBI: two-sided Wilcoxon "
        f"signed-rank test of per-query medians against `{paper.REFERENCE_PLANNER}` in the same space, over "
        "the queries both have (time: all trials; cost: successful trials), Holm-corrected over all "
        f"comparisons in this table; better/worse at family-wise α = {stats.ALPHA} by the sign of the "
        'Hodges–Lehmann shift, otherwise "no difference shown". n/a: undefined (no samples).',
        "",
        "(stand-in): an OMPL planner that substitutes for the paper's algorithm, which is not "
        "available; its paper columns are the substituted algorithm's.",
        "",
        paper.PAPER_FOOTNOTE,
        "",
        *render_budget_markdown(budget_rows(group_trials(records).get(region, {}), budget_values), budget_values),
        "## Planner parameters",
        "",
        *_params_lines(records),
        "",
    ]
    return "\n".join(parts)


def render_claims_section(records: Sequence[Record], named: Sequence[Record], split: str | None = "test") -> list[str]:
    """The claims table (:mod:`towerbench.bench.claims`) of ``records``, computed from their rows."""
    chosen, label = claims.select_split(records, split)
    tables = {r: region_rows(r, g, n_boot=1) for r, g in group_trials(chosen).items()}
    return claims.render_claims(claims.claims(tables, named), label)


def render_index(
    regions: Sequence[int],
    plot_files: dict[int, list[str]],
    records: Sequence[Record],
    loaded: LoadedResults,
    command: str,
) -> str:
    """The ``index.md`` file linking tables, CSVs and plots."""
    parts = [
        "# towerbench leaderboard",
        "",
        "<!-- generated by `towerbench leaderboard`; do not edit by hand -->",
        "",
        'Measured results of the towerbench benchmark (reproducing Liu et al. 2026, "BBI-RRT* Connect", '
        "Actuators 15, 285), next to the paper's reported numbers (marked †).",
        "",
        *provenance_lines(records, loaded, command),
        "",
        "## Tables",
        "",
        "- All regions: [leaderboard.csv](leaderboard.csv)",
    ]
    for r in regions:
        parts.append(f"- Region {r}: [region{r}.md](region{r}.md), [region{r}.csv](region{r}.csv)")
    if any(plot_files.values()):
        parts += ["", "## Plots", ""]
        for r in regions:
            links = ", ".join(f"[{Path(p).stem.split('_', 1)[1]}]({p})" for p in plot_files.get(r, []))
            if links:
                parts.append(f"- Region {r}: {links}")
    named = named_rows(records, n_boot=1)
    parts += ["", *render_named_table(named)]
    parts += [*render_claims_section(records, named)]
    parts += [
        "## Paper, Table 6 (Test A on the physical robot; reported, not measured here) †",
        "",
        "| Algorithm | Planning time (s) † | Path cost † | Planning success (%) † | Execution success (%) † |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, row in paper.PAPER_TABLE6.items():
        parts.append("| " + " | ".join([name, *table6_cells(row)]) + " |")
    parts += ["", paper.PAPER_FOOTNOTE.replace("Tables 2–4", "Tables 2–4 and 6"), ""]
    return "\n".join(parts)
