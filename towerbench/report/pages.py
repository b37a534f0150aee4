"""The leaderboard's pages: the matched-budget tables, the Tests A/B table, the per-region pages and the index.

The rows come from :mod:`towerbench.report.tables`; this module turns them into the Markdown files
(``region<r>.md``, ``index.md`` with the generated claims table).
"""

from __future__ import annotations

import json
import logging
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from towerbench import stats
from towerbench.experiment.settings import setting_suffixes
from towerbench.report import budgets, claims, paper
from towerbench.report.data import (
    RESULTS_NAME,
    Groups,
    LoadedResults,
    Record,
    TableKey,
    commits,
    group_trials,
    hosts,
    slice_of,
)
from towerbench.report.tables import (
    NA,
    fmt,
    markdown_table,
    named_rows,
    region_rows,
    table6_cells,
)

log = logging.getLogger(__name__)


def budget_rows(groups: Groups, budget_values: Sequence[float] = budgets.DEFAULT_BUDGETS) -> list[Record]:
    """One matched-budget row per variant of a table: first-solution median and a cell per budget."""
    suffixes = setting_suffixes(groups)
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
        cells = [r["algorithm"], str(r["trials"]), fmt(".3f")(r["first_solution_median_s"])]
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


#: Difficulty classes of a screened query, in table order (:func:`difficulty_class`).
DIFFICULTY_CLASSES = ("straight line free", "detour", "narrow passage")


def difficulty_class(label: dict[str, Any] | None) -> str | None:
    """The class of a query's screening label: free straight line, a detour, or a narrow passage."""
    if not label:
        return None
    if label.get("straight_line_free"):
        return DIFFICULTY_CLASSES[0]
    return DIFFICULTY_CLASSES[2] if label.get("narrow_passage") else DIFFICULTY_CLASSES[1]


def render_difficulty_markdown(groups: Groups) -> list[str]:
    """Executable and geometric success per difficulty class of the screened queries (empty for legacy sets)."""
    classes: dict[tuple[str, int], str] = {}
    detours: dict[str, list[float]] = defaultdict(list)
    for recs in groups.values():
        for t in recs:
            c = difficulty_class(t.get("query_difficulty"))
            if c is not None and (t["space"], t["query"]) not in classes:
                classes[(t["space"], t["query"])] = c
                detours[c].append(float(t["query_difficulty"].get("detour_ratio", math.nan)))
    if not classes:
        return []
    present = [c for c in DIFFICULTY_CLASSES if c in detours]
    head = " | ".join(f"{c} ({len(detours[c])} q, detour ×{stats.median(detours[c]):.2f})" for c in present)
    out = [
        "## By query difficulty",
        "",
        "Executable SR (%) / geometric SR (%) per difficulty class of the screened queries (the label in the "
        "query file: straight line free; a detour the oracle found; a narrow passage: no oracle path once the "
        "tower is inflated by 1 cm). Detour ×: median over the class's queries of the oracle path length over "
        "the straight distance.",
        "",
        f"| Algorithm | {head} | Planner |",
        "|---|" + "---:|" * len(present) + "---|",
    ]
    suffixes = setting_suffixes(groups)
    for variant, recs in groups.items():
        cells = []
        for c in present:
            ts = [t for t in recs if classes.get((t["space"], t["query"])) == c]
            ok = sum(bool(t["executable"]) for t in ts)
            geo = sum(bool(t["geometric_success"]) for t in ts)
            cells.append(f"{100 * ok / len(ts):.0f} / {100 * geo / len(ts):.0f}" if ts else NA)
        label = variant.planner + suffixes[variant]
        name = paper.display_name(variant.planner) + suffixes[variant]
        out.append(f"| {name} | " + " | ".join(cells) + f" | `{label}` |")
    return [*out, ""]


# --------------------------------------------------------------------------- files
def render_named_table(rows: Sequence[Record]) -> list[str]:
    """Markdown of :func:`named_rows` next to the paper's Table 6 (Test A), both execution modes."""
    if not rows:
        return []
    out = [
        "## Tests A and B (Region 1, named queries), measured, with simulated execution",
        "",
        "| Query | Algorithm | Trials | Time (s) | Cost (cm) | SR (%) | Execution success, dense (%) | Outcomes "
        "| Execution success, waypoints (%) | Outcomes, waypoints "
        "| Paper time (s) † | Paper cost † | Paper SR (%) † | Paper execution (%) † | Planner |",
        "|---|---|---:|---:|---:|---:|---:|---|---:|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        paper_cells = [NA] * 4 if r["paper_t6"] is None else table6_cells(r["paper_t6"])
        outcomes = ", ".join(f"{k} {v}" for k, v in r["execution_reasons"].items()) or NA
        outcomes_wp = ", ".join(f"{k} {v}" for k, v in r.get("execution_reasons_waypoints", {}).items()) or NA
        cells = [
            r["query_name"],
            r["algorithm"],
            str(r["trials"]),
            fmt(".3f")(r["time_mean_s"]),
            fmt(".2f")(r["cost_mean_cm"]),
            fmt(".0f")(r["success_pct"]),
            fmt(".0f")(r["execution_pct"]),
            outcomes,
            fmt(".0f")(r.get("execution_waypoints_pct")),
            outcomes_wp,
            *paper_cells,
            f"`{r['label']}`",
        ]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    out += [
        "",
        "SR: executable success (the dense path is collision-free, at or above 0.05 C_MAX and on one IK branch). "
        "Execution success, over all trials (a planning failure counts as an execution failure), in PyBullet "
        "position control without contact, near-singular configuration (manipulability < 0.05 C_MAX) or "
        "tracking error > 0.02 rad: *dense* tracks the dense path the motion check validated, time-parameterised "
        "with TOPP-RA; *waypoints* moves point to point in joint space between the planner's waypoints' joint "
        "vectors (what a controller does with the list of joint waypoints). Outcomes: of the executed paths.",
        "",
    ]
    return out


def _dict_line(d: dict[str, Any]) -> str:
    return ", ".join(f"{k}={d[k]}" for k in sorted(d)) or "(none recorded)"


def provenance_lines(records: Sequence[Record], loaded: LoadedResults, command: str) -> list[str]:
    """Markdown bullet lines: trials, inputs, machines, versions, code commits, command — all from the records."""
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
    for h in hosts(records):
        lines.append(f"- Machine: {_dict_line(h)}")
    ver = {k: " / ".join(sorted(v)) for k, v in versions.items()}
    lines.append(f"- Versions: {_dict_line(ver)}")
    code = ", ".join(f"{label} ({n} trials)" for label, n in commits(records).items())
    lines.append(f"- Code commits: {code} (`unknown`: records written before commits were recorded)")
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


def first_solution_check(rows: Sequence[Record], baseline: str = "ompl_rrt_connect") -> list[str]:
    """One generated sentence: is bbirrt's median first-solution time below OMPL RRTConnect's median total time?

    Both are medians over queries of per-query medians, on the same queries, checker and budget (the table's).
    """
    ref = next((r for r in rows if r["planner"] == paper.REFERENCE_PLANNER and r["label"] == r["planner"]), None)
    base = next((r for r in rows if r["planner"] == baseline and r["label"] == r["planner"]), None)
    if ref is None or base is None:
        return []
    first, total = ref["first_solution_median_s"], base["time_query_median_s"]
    if not (math.isfinite(first) and math.isfinite(total)):
        return []
    verdict = "below" if first < total else "not below"
    return [
        f"First solution: `{paper.REFERENCE_PLANNER}`'s median first-solution time ({first:.4f} s) is {verdict} "
        f"`{baseline}`'s median total planning time ({total:.4f} s) in this table.",
        "",
    ]


def render_region_markdown(
    region: int,
    rows: Sequence[Record],
    records: Sequence[Record],
    loaded: LoadedResults,
    command: str,
    n_boot: int = stats.N_BOOTSTRAP,
    budget_values: Sequence[float] = budgets.DEFAULT_BUDGETS,
    title: str | None = None,
) -> str:
    """The ``region<r>.md`` file: title, provenance, table, footnotes, matched budgets, by difficulty, parameters.

    ``title`` names the table (default ``Region <r>``; a planning space or a held-out tower says so).
    """
    groups = group_trials(records).get(region, {})
    parts = [
        f"# {title or f'Region {region}'}: measured planning results",
        "",
        "<!-- generated by `towerbench leaderboard`; do not edit by hand -->",
        "",
        *provenance_lines(records, loaded, command),
        "",
        markdown_table(rows),
        *first_solution_check(rows),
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
        *render_budget_markdown(budget_rows(groups, budget_values), budget_values),
        *render_difficulty_markdown(groups),
        "## Planner parameters",
        "",
        *_params_lines(records),
        "",
    ]
    return "\n".join(parts)


def claim_items(
    records: Sequence[Record], named: Sequence[Record], split: str | None = "test"
) -> tuple[list[claims.Claim], str]:
    """The paper's claims checked on ``records`` (the chosen split), and the label of what they were checked on."""
    main = [r for r in records if r.get("query_file") is not None or slice_of(r).is_main]
    chosen, label = claims.select_split(main, split)
    tables = {r: region_rows(r, g, n_boot=1) for r, g in group_trials(chosen).items()}
    return claims.claims(tables, named), label


def render_index(
    tables: Sequence[TableKey],
    plot_files: dict[TableKey, list[str]],
    records: Sequence[Record],
    loaded: LoadedResults,
    command: str,
    named: Sequence[Record] | None = None,
    claim_list: tuple[list[claims.Claim], str] | None = None,
) -> str:
    """The ``index.md`` file linking tables, CSVs and plots (main slice first, then spaces and held-out towers).

    ``named`` (:func:`named_rows`) and ``claim_list`` (:func:`claim_items`) are computed from ``records`` where
    the caller has not already.
    """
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
        "- All tables: [leaderboard.csv](leaderboard.csv)",
    ]
    for k in tables:
        parts.append(f"- {k.title}: [{k.stem}.md]({k.stem}.md), [{k.stem}.csv]({k.stem}.csv)")
    if any(plot_files.values()):
        parts += ["", "## Plots", ""]
        for k in tables:
            links = ", ".join(f"[{Path(p).stem.rsplit('_', 1)[1]}]({p})" for p in plot_files.get(k, []))
            if links:
                parts.append(f"- {k.title}: {links}")
    named = named_rows(records, n_boot=1) if named is None else named
    parts += ["", *render_named_table(named)]
    parts += claims.render_claims(*(claim_items(records, named) if claim_list is None else claim_list))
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
