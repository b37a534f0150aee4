"""The paper's claims, verdict by verdict, generated from the trial records (never written by hand).

Each claim of Liu et al. 2026 is checked in the same setting as the paper's tables (per region, task space, the
planners' default configuration) and on one query split (``split`` field of the records; the test split by
default, all records where none carries a split). A verdict is ``holds``, ``does not hold`` or
``not testable here``, each with its reason. :func:`render_claims` gives the Markdown that
``leaderboard/index.md`` carries and :func:`update_readme` copies it word for word into the README between
the ``<!-- claims:begin -->`` / ``<!-- claims:end -->`` markers.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from towerbench.report import paper

Record = dict[str, Any]

HOLDS = "holds"
FAILS = "does not hold"
UNTESTABLE = "not testable here"
#: "Close to A*": the paper's BBI/A* cost ratios are 1.010, 1.025 and 1.043; within 5 % counts as close.
COST_CLOSE = 1.05
BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    where: str
    paper: str
    ours: str
    verdict: str
    reason: str


def _f(v: float, spec: str) -> str:
    return format(v, spec) if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def select_split(records: Sequence[Record], split: str | None) -> tuple[list[Record], str]:
    """The records of ``split`` and a label; all records (labelled as such) where none carries a split."""
    if split is None or not any("split" in r for r in records):
        return list(records), "all queries (records carry no split)"
    return [r for r in records if r.get("split") == split], f"{split} split"


def _region_claims(region: int, rows: Sequence[Record]) -> list[Claim]:
    task = [r for r in rows if r["space"] == "task"]
    by = {r["planner"]: r for r in task if r["label"] == r["planner"]}  # default configuration only
    where = f"Region {region}"
    bbi = by.get(paper.REFERENCE_PLANNER)
    p_bbi = paper.paper_row(paper.REFERENCE_PLANNER, region)
    if bbi is None or p_bbi is None:
        return [Claim("all table claims", where, "", "", UNTESTABLE, "no bbirrt task-space row in this region")]
    out = []
    # shortest time: by the paired test (per-query medians, Holm), not by a stop-rule-driven mean
    faster = [r for r in task if r["time_vs_reference"].startswith("better")]
    others = [r for r in task if r is not bbi and math.isfinite(r["time_query_median_s"])]
    fastest = min(others, key=lambda r: r["time_query_median_s"], default=None)
    ours = f"bbirrt median {_f(bbi['time_query_median_s'], '.3f')} s"
    if fastest is not None:
        ours += f"; fastest other {fastest['label']} {_f(fastest['time_query_median_s'], '.3f')} s"
    if faster:
        verdict, reason = (
            FAILS,
            "significantly faster: " + ", ".join(f"{r['label']} ({r['time_vs_reference']})" for r in faster),
        )
    elif fastest is not None and fastest["time_query_median_s"] < bbi["time_query_median_s"]:
        verdict, reason = FAILS, f"{fastest['label']} has a lower median time (no significant difference shown)"
    else:
        verdict, reason = HOLDS, "lowest median time; no row significantly faster (Wilcoxon, Holm)"
    out.append(Claim("shortest planning time", where, f"{p_bbi.time_s:.2f} s (lowest)", ours, verdict, reason))
    # cost close to A*
    a = by.get("a_star")
    p_a = paper.paper_row("a_star", region)
    paper_ratio = f"{p_bbi.cost:.2f} vs A* {p_a.cost:.2f}" if p_a else "n/a"
    if a is None or not (math.isfinite(a["cost_mean_cm"]) and math.isfinite(bbi["cost_mean_cm"])):
        out.append(Claim("cost close to A*", where, paper_ratio, "n/a", UNTESTABLE, "no A* row with a cost"))
    else:
        ratio = bbi["cost_mean_cm"] / a["cost_mean_cm"]
        ok = ratio <= COST_CLOSE
        out.append(
            Claim(
                "cost close to A*",
                where,
                paper_ratio,
                f"{bbi['cost_mean_cm']:.2f} vs {a['cost_mean_cm']:.2f} cm (×{ratio:.3f})",
                HOLDS if ok else FAILS,
                f"at most {100 * (COST_CLOSE - 1):.0f} % above A* (means over each planner's successful trials)"
                if ok
                else f"more than {100 * (COST_CLOSE - 1):.0f} % above A*",
            )
        )
    # 100 % success
    sr = bbi["success_pct"]
    out.append(
        Claim(
            "100 % success rate",
            where,
            f"{p_bbi.success_pct:.0f} %",
            f"{_f(sr, '.1f')} % of {bbi['trials']}",
            HOLDS if sr == 100.0 else FAILS,
            "every trial succeeded" if sr == 100.0 else f"{bbi['trials'] - bbi['successes']} failed trial(s)",
        )
    )
    # smallest SD: within-query SD (the paper's SD is over runs of one scenario)
    sds = [r for r in task if math.isfinite(r["time_sd_within_s"])]
    low = min(sds, key=lambda r: r["time_sd_within_s"], default=None)
    ok = low is bbi
    out.append(
        Claim(
            "smallest time SD",
            where,
            f"{p_bbi.time_sd_s:.2f} s (lowest)",
            f"bbirrt {_f(bbi['time_sd_within_s'], '.3f')} s within-query"
            + ("" if low is None or ok else f"; lowest {low['label']} {low['time_sd_within_s']:.3f} s"),
            HOLDS if ok else FAILS,
            "lowest within-query SD" if ok else f"{low['label'] if low else 'another row'} varies less",
        )
    )
    return out


def _named_claims(named: Sequence[Record]) -> list[Claim]:
    out = []
    test_b = [r for r in named if r.get("query_name") == "test_b" and r["label"] == r["planner"]]
    if not test_b:
        out.append(Claim("singularity avoidance", "Test B", "qualitative (Fig.)", "n/a", UNTESTABLE, "no Test B runs"))
    else:
        best = max(
            test_b, key=lambda r: r["min_manipulability_mean"] if math.isfinite(r["min_manipulability_mean"]) else -1
        )
        bbi = next((r for r in test_b if r["planner"] == paper.REFERENCE_PLANNER), None)
        ok = bbi is best
        ours = f"bbirrt min manipulability {_f(bbi['min_manipulability_mean'], '.4g')}" if bbi else "no bbirrt run"
        if not ok:
            ours += f"; highest {best['label']} {_f(best['min_manipulability_mean'], '.4g')}"
        out.append(
            Claim(
                "singularity avoidance (highest min manipulability)",
                "Test B",
                "qualitative (Fig.)",
                ours,
                HOLDS if ok else FAILS,
                "highest mean of per-trial minima" if ok else f"{best['label']} stays farther from singularities",
            )
        )
    test_a = [r for r in named if r.get("query_name") == "test_a" and r["label"] == r["planner"]]
    executed = [r for r in test_a if math.isfinite(r["execution_pct"])]
    bbi = next((r for r in executed if r["planner"] == paper.REFERENCE_PLANNER), None)
    others = ", ".join(f"{k} {v.execution_pct:.0f} %" for k, v in paper.PAPER_TABLE6.items() if v.execution_pct)
    if bbi is None:
        out.append(
            Claim("execution success (Table 6)", "Test A", others, "n/a", UNTESTABLE, "no executed bbirrt Test A runs")
        )
    else:
        top = max(executed, key=lambda r: r["execution_pct"])
        low = min(executed, key=lambda r: r["execution_pct"])
        ok = bbi["execution_pct"] >= top["execution_pct"]
        tied = ok and low["execution_pct"] >= bbi["execution_pct"]
        if tied:  # the paper's claim is an advantage over the baselines; a tie shows none
            verdict, why = (
                FAILS,
                (
                    f"every planner executes {bbi['execution_pct']:.0f} % here: no advantage (the baselines' 40–64 % "
                    "on the physical robot is not reproduced in simulation)"
                ),
            )
        else:
            verdict = HOLDS if ok else FAILS
            why = ("highest" if ok else "lower than another planner") + " in simulation (PyBullet + TOPP-RA)"
        out.append(
            Claim(
                "highest execution success (Table 6)",
                "Test A (simulated)",
                f"BBI not given as a number; {others}",
                f"bbirrt {bbi['execution_pct']:.0f} % of {bbi['execution_trials']}"
                + ("" if ok else f"; {top['label']} {top['execution_pct']:.0f} %"),
                verdict,
                why,
            )
        )
    out += _test_b_execution(named)
    return out


def _test_b_execution(named: Sequence[Record]) -> list[Claim]:
    """The central claim: bbirrt's paths execute where the baselines fall into singular configurations."""
    claim, where, paper_fig = "executes where baselines fall into singularities", "Test B (simulated)", "§4.2, Fig. 8"
    rows = [r for r in named if r.get("query_name") == "test_b" and r["label"] == r["planner"]]
    rows = [r for r in rows if math.isfinite(r["execution_pct"])]
    bbi = next((r for r in rows if r["planner"] == paper.REFERENCE_PLANNER), None)
    if bbi is None:
        return [Claim(claim, where, paper_fig, "n/a", UNTESTABLE, "no executed bbirrt Test B runs")]
    others = [r for r in rows if r is not bbi]
    if not others:
        return [Claim(claim, where, paper_fig, "n/a", UNTESTABLE, "no executed baseline Test B runs")]
    best = max(others, key=lambda r: r["execution_pct"])
    singular = sum(r["execution_reasons"].get("singular", 0) for r in others)
    wp = bbi.get("execution_waypoints_pct", math.nan)
    ours = (
        f"bbirrt {bbi['execution_pct']:.0f} % of {bbi['execution_trials']} (dense; waypoints {_f(wp, '.0f')} %); "
        f"best baseline {best['label']} {best['execution_pct']:.0f} %; baselines' singular stops: {singular}"
    )
    ok = bbi["execution_pct"] > best["execution_pct"]
    why = (
        "bbirrt executes more often than every baseline"
        if ok
        else f"{best['label']} executes at least as often; bbirrt's own paths stop as "
        + (", ".join(f"{k} {v}" for k, v in bbi["execution_reasons"].items()) or "planning failures")
    )
    return [Claim(claim, where, paper_fig, ours, HOLDS if ok else FAILS, why)]


def claims(region_tables: dict[int, Sequence[Record]], named: Sequence[Record]) -> list[Claim]:
    """Every claim: per region from its rows (``leaderboard_tables.region_rows``), then Tests A and B."""
    out: list[Claim] = []
    for region in sorted(region_tables):
        out += _region_claims(region, region_tables[region])
    return out + _named_claims(named)


def render_claims(items: Sequence[Claim], split_label: str) -> list[str]:
    """Markdown lines of the claims table."""
    out = [
        "## The paper's claims, verdict by verdict",
        "",
        f"Generated from the records ({split_label}; task space; each planner's default configuration). "
        "Paper figures marked †.",
        "",
        "| Claim | Where | Paper † | Ours | Verdict | Why |",
        "|---|---|---|---|---|---|",
    ]
    for c in items:
        cells = [c.claim, c.where, c.paper, c.ours, f"**{c.verdict}**", c.reason]
        out.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    return [*out, ""]


def update_readme(readme: str | Path, lines: Sequence[str]) -> bool:
    """Replace the text between the claims markers of ``readme`` by ``lines``; returns whether it changed.

    Raises:
        ValueError: The file lacks the markers.
    """
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise ValueError(f"{path} has no {BEGIN} … {END} block")
    new = pattern.sub(lambda _: "\n".join([BEGIN, *lines, END]), text)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text
