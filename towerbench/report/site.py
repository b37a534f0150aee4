"""The leaderboard as a static web page: ``<out>/site/index.html`` with its script and style sheet.

``towerbench leaderboard`` writes the page next to the Markdown tables (``site=false`` skips it). The page
needs no server and nothing from the network: open ``site/index.html`` as a file. It shows

- per region, one sortable summary table per planning space (the record's ``space``) and
  budget (time limit, iteration cap and the other settings that make two rows comparable), the same rows
  as ``region<r>.md``; the region's PNG plots (read from ``../plots``, where the leaderboard wrote them);
- per region, a table of the trials, one row per trial, filterable by planner and query; clicking a row
  opens the trial: its ``trial_id``, status and figures, the tool-tip path (three projections and the
  coordinates), the manipulability along the path where it can be computed, and a link to the MCAP
  recording when the file is present;
- the named-query runs (the paper's Tests A and B) in the same layout;
- the claims table, only when one is given (:func:`write_site`'s ``claims``).

All data is embedded as JSON in ``index.html`` (every ``<``, ``>`` and ``&`` escaped, so no string in a
record can close the script element). The page is byte-identical when written again from the same results
with the same arguments: no timestamps, keys sorted, rows in leaderboard order, numbers in Python's
shortest round-trip form.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import stats
from towerbench.experiment import results
from towerbench.experiment.config import NAMED_QUERIES
from towerbench.experiment.settings import BUDGET_FIELDS, setting_suffixes
from towerbench.report.data import (
    RESULTS_NAME,
    Groups,
    LoadedResults,
    Record,
    TableKey,
    group_named,
    trial_id,
)
from towerbench.report.tables import named_rows

log = logging.getLogger(__name__)

#: Sub-directory of the leaderboard's output directory that holds the page.
SITE_DIR = "site"
#: Static files copied next to ``index.html`` (packaged under ``towerbench/report/site_assets``).
ASSETS: tuple[str, ...] = ("site.css", "site.js")
#: Id of the ``<script type="application/json">`` element holding the data.
DATA_ID = "towerbench-data"
#: Decimal places kept for path coordinates (metres: 0.1 mm, finer than the page can show) and joint angles (rad).
COORD_DIGITS = 4

#: Summary table columns: (row key, header, decimals; None = text).
SUMMARY_COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("label", "Planner", None),
    ("algorithm", "Algorithm", None),
    ("trials", "Trials", 0),
    ("time_mean_s", "Time (s)", 3),
    ("time_sd_within_s", "SD within query (s)", 3),
    ("cost_mean_cm", "Cost (cm)", 2),
    ("cost_sd_within_cm", "Cost SD within query", 2),
    ("success_pct", "SR (%)", 1),
    ("queries", "Queries", 0),
    ("time_sd_s", "Overall SD (s)", 3),
    ("time_query_median_s", "Median time (s)", 3),
    ("first_solution_median_s", "First solution, median (s)", 3),
    ("min_manipulability_mean", "Min manipulability", 5),
    ("collision_checks_mean", "Collision checks", 0),
    ("execution_pct", "Execution (%)", 0),
    ("time_vs_reference", "Time vs BBI (Wilcoxon, Holm)", None),
    ("cost_vs_reference", "Cost vs BBI (Wilcoxon, Holm)", None),
    ("paper_time_s", "Paper time (s) †", 2),
    ("paper_cost", "Paper cost †", 2),
    ("paper_success_pct", "Paper SR (%) †", 0),
)
#: Extra leading column of the named-query summary.
NAMED_COLUMN = ("query_name", "Query", None)
#: Extra trailing column of the named-query summary: the joint-waypoint execution mode.
NAMED_WAYPOINT_COLUMN = ("execution_waypoints_pct", "Execution, waypoints (%)", 0)
#: Trial table columns: (trial key, header, decimals; None = text).
TRIAL_COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("label", "Planner", None),
    ("space", "Space", None),
    ("query_name", "Query", None),
    ("run", "Run", 0),
    ("seed", "Seed", 0),
    ("status", "Status", None),
    ("time_s", "Time (s)", 3),
    ("first_solution_time_s", "First solution (s)", 3),
    ("cost_cm", "Cost (cm)", 2),
    ("min_manipulability", "Min manipulability", 5),
    ("collision_checks", "Collision checks", 0),
    ("iterations", "Iterations", 0),
    ("execution_reason", "Execution", None),
)

#: ``(s, manipulability)`` along a trial's path, or None (``leaderboard.manipulability_profile``).
ProfileFn = Callable[[Record], "tuple[np.ndarray, np.ndarray] | None"]


# --------------------------------------------------------------------------- JSON values
def _clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats become null, numpy scalars and arrays become Python values."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def _rounded(points: Any, digits: int = COORD_DIGITS) -> list[list[float]] | None:
    if not points:
        return None
    return [[round(float(x), digits) for x in p] for p in points]


def embed_json(data: Any) -> str:
    """``data`` as JSON text safe inside an HTML ``<script>`` element (``<``, ``>``, ``&`` as ``\\u`` escapes).

    The escapes occur only inside JSON strings, so ``JSON.parse`` of the element's text returns ``data``.
    """
    text = json.dumps(_clean(data), sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _columns(spec: Iterable[tuple[str, str, int | None]]) -> list[dict[str, Any]]:
    return [{"key": k, "title": t, "digits": d} for k, t, d in spec]


# --------------------------------------------------------------------------- recordings
def recording_dirs(results_dir: str | Path) -> dict[str, Path]:
    """``{trial identity: directory of its results.jsonl}`` for the records that name a recording.

    Files are read in the leaderboard's order (sorted relative paths), so the later file wins, as in
    :func:`~towerbench.report.data.load_results`; invalid lines are skipped silently (the
    leaderboard has already warned about them).
    """
    root = Path(results_dir)
    out: dict[str, Path] = {}
    for path in sorted(root.rglob(RESULTS_NAME), key=lambda p: p.relative_to(root).as_posix()):
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            if '"recording"' not in line:
                continue
            try:
                rec = results.parse_line(line)
            except results.ResultsError:
                continue
            if rec.get("recording"):
                out[trial_id(rec)] = path.parent
    return out


def _mcap_link(rec: Record, tid: str, dirs: Mapping[str, Path], site_dir: Path) -> str | None:
    """Relative URL from the page to the trial's MCAP file, or None where the file is not there."""
    name = rec.get("recording")
    if not name or tid not in dirs:
        return None
    path = dirs[tid] / name
    if not path.is_file():
        return None
    try:
        return Path(os.path.relpath(path.resolve(), site_dir.resolve())).as_posix()
    except ValueError:  # another drive (Windows): no relative path exists
        return path.resolve().as_uri()


# --------------------------------------------------------------------------- page data
def trial_entry(
    rec: Record, label: str, profile: ProfileFn | None, dirs: Mapping[str, Path], site_dir: Path
) -> dict[str, Any]:
    """The page's view of one trial: table cells plus the detail view's path, profile and MCAP link."""
    tid = trial_id(rec)
    prof = profile(rec) if profile is not None else None
    manip = None
    if prof is not None:
        s, m = prof
        manip = [[round(float(a), 6), float(f"{b:.6g}")] for a, b in zip(s, m, strict=True)]
    out = {k: rec.get(k) for k, _, _ in TRIAL_COLUMNS if k not in ("label", "query_name")}
    out.update(
        trial_id=tid,
        label=label,
        planner=rec["planner"],
        query=rec["query"],
        query_name=rec.get("query_name", str(rec["query"])),
        region=rec["region"],
        success=rec["executable"],  # the page's name for it
        executed=rec.get("executed"),
        error=rec.get("error"),
        planner_params=rec.get("planner_params") or {},
        ee_path=_rounded(rec.get("ee_path")),
        joint_path=_rounded(rec.get("joint_path")),
        manipulability=manip,
        mcap=_mcap_link(rec, tid, dirs, site_dir),
    )
    return out


def _budget_key(settings: Mapping[str, Any]) -> str:
    return json.dumps({f: settings.get(f) for f in BUDGET_FIELDS}, sort_keys=True, default=str)


def _budget_label(settings: Mapping[str, Any], differing: Sequence[str]) -> str:
    """Human label of a budget: the time limit and iteration cap, plus any other budget field that differs."""
    parts = [f"time limit {settings.get('time_limit')} s"]
    if settings.get("max_iterations") is not None:
        parts.append(f"at most {settings['max_iterations']} iterations")
    if settings.get("stop_at_first"):
        parts.append("stop at first solution")
    parts += [f"{f}={settings.get(f)}" for f in differing if f not in ("time_limit", "max_iterations", "stop_at_first")]
    return ", ".join(parts)


def summary_tables(rows: Sequence[Record], spaces: Sequence[str]) -> list[dict[str, Any]]:
    """One table per (space, budget) of a region's rows (``spaces[i]`` is row ``i``'s space), first-seen order."""
    keys = [(space, _budget_key(r["settings"])) for r, space in zip(rows, spaces, strict=True)]
    budgets = {k: json.loads(k) for _, k in keys}
    differing = [f for f in BUDGET_FIELDS if len({json.dumps(b.get(f), default=str) for b in budgets.values()}) > 1]
    tables: dict[tuple[str, str], dict[str, Any]] = {}
    for row, key in zip(rows, keys, strict=True):
        if key not in tables:
            budget = _budget_label(budgets[key[1]], differing)
            # "tier": the page's data key (site.js) keeps its old name, so the committed page regenerates unchanged
            tables[key] = {"tier": key[0], "budget": budget, "title": f"{key[0]} · {budget}", "rows": []}
        tables[key]["rows"].append(row)
    return list(tables.values())


def _summary_row(row: Record, columns: Sequence[tuple[str, str, int | None]]) -> dict[str, Any]:
    out = {k: row.get(k) for k, _, _ in columns}
    out["planner"] = row["planner"]
    out["is_reference"] = bool(row.get("is_reference"))  # its p-value cells read "—", as in the Markdown
    return out


def _section(
    sid: str,
    title: str,
    groups: Groups,
    rows: Sequence[Record],
    columns: Sequence[tuple[str, str, int | None]],
    trials: list[dict[str, Any]],
    make_trial: Callable[[Record, str], dict[str, Any]],
    plots: Sequence[str] = (),
) -> dict[str, Any]:
    """A section of the page: summary tables, plots and the trial table of ``groups`` (trials appended)."""
    suffixes = setting_suffixes(groups)
    spaces = []
    for row in rows:
        match = [
            v
            for v in groups
            if (v.planner, v.space, v.planner + suffixes[v]) == (row["planner"], row["space"], row["label"])
        ]
        spaces.append(str(match[0].space) if match else str(row["space"]))
    first = len(trials)
    for variant, recs in groups.items():
        trials += [make_trial(t, variant.planner + suffixes[variant]) for t in recs]
    tables = summary_tables(rows, spaces)
    for t in tables:
        t["rows"] = [_summary_row(r, columns) for r in t["rows"]]
    return {
        "id": sid,
        "title": title,
        "columns": _columns(columns),
        "tables": tables,
        "plots": [f"../{p}" for p in plots],
        "trials": list(range(first, len(trials))),
    }


def site_data(
    site_dir: Path,
    loaded: LoadedResults,
    grouped: Mapping[int, Groups] | Mapping[TableKey, Groups],
    rows: Sequence[Record],
    *,
    plot_files: Mapping[Any, Sequence[str]] | None = None,
    results_dir: str | Path | None = None,
    n_boot: int = stats.N_BOOTSTRAP,
    command: str = "",
    profile: ProfileFn | None = None,
    claims: Sequence[Mapping[str, Any] | Any] | None = None,
) -> dict[str, Any]:
    """Everything the page shows, as one JSON-ready dict (see :func:`write_site` for the arguments)."""
    dirs = recording_dirs(results_dir) if results_dir is not None else {}
    trials: list[dict[str, Any]] = []

    def make_trial(rec: Record, label: str) -> dict[str, Any]:
        return trial_entry(rec, label, profile, dirs, site_dir)

    sections = []
    for key, groups in grouped.items():
        if isinstance(key, TableKey):  # a planning space or held-out tower of a region: its own section
            sid, title, region = key.stem, key.title.replace("`", ""), key.region  # Markdown quotes: not HTML
            table_rows = [r for r in rows if r.get("table", f"region{r['region']}") == sid]
        else:
            sid, title, region = f"region{key}", f"Region {key}", int(key)
            table_rows = [r for r in rows if r["region"] == region]
        sections.append(
            _section(
                sid, title, groups, table_rows, SUMMARY_COLUMNS, trials, make_trial, (plot_files or {}).get(key, ())
            )
        )
    named = named_rows(loaded.records, n_boot)
    if named:
        by_query = group_named(loaded.records, NAMED_QUERIES)
        merged: Groups = {}
        for groups in by_query.values():
            for v, recs in groups.items():
                merged.setdefault(v, []).extend(recs)
        sections.append(
            _section(
                "named",
                "Tests A and B (region 1, named queries)",
                merged,
                named,
                (NAMED_COLUMN, *SUMMARY_COLUMNS, NAMED_WAYPOINT_COLUMN),
                trials,
                make_trial,
            )
        )
    # a planner's parameters repeat in every one of its trials: the page keeps each distinct set once
    param_sets: dict[str, int] = {}
    for t in (t for t in trials if "planner_params" in t):
        key = json.dumps(t.pop("planner_params"), sort_keys=True, default=str)
        t["params"] = param_sets.setdefault(key, len(param_sets))
    data: dict[str, Any] = {
        "title": "towerbench leaderboard",
        "planner_params": [json.loads(k) for k in param_sets],
        "provenance": {
            "trials": len(loaded.records),
            "files": len(loaded.files),
            "lines": loaded.n_lines,
            "invalid": loaded.n_invalid,
            "duplicates": loaded.n_duplicates,
            "sha256": loaded.digest,
            "command": command,
        },
        "sections": sections,
        "trial_columns": _columns(TRIAL_COLUMNS),
        "trials": trials,
        "claims": None,
    }
    if claims:
        items = [dataclasses.asdict(c) if dataclasses.is_dataclass(c) else dict(c) for c in claims]
        names = list(dict.fromkeys(k for c in items for k in c))
        data["claims"] = {"columns": names, "rows": [[c.get(k) for k in names] for c in items]}
    return data


# --------------------------------------------------------------------------- files
def render_html(data: Mapping[str, Any]) -> str:
    """``index.html``: a static shell, the embedded data and the script that builds the page from it."""
    title = str(data.get("title", "towerbench leaderboard")).replace("&", "&amp;").replace("<", "&lt;")
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            '<meta name="generator" content="towerbench leaderboard">',
            f"<title>{title}</title>",
            '<link rel="stylesheet" href="site.css">',
            "</head>",
            "<body>",
            "<!-- generated by `towerbench leaderboard`; do not edit by hand -->",
            f'<header><h1>{title}</h1><div id="provenance"></div></header>',
            '<nav id="controls" aria-label="filters"></nav>',
            '<main id="content"><noscript>This page builds its tables with JavaScript; the same numbers are in '
            "the Markdown and CSV files next to this directory.</noscript></main>",
            '<aside id="detail" hidden aria-live="polite"></aside>',
            f'<script type="application/json" id="{DATA_ID}">{embed_json(data)}</script>',
            '<script src="site.js"></script>',
            "</body>",
            "</html>",
            "",
        ]
    )


def asset_text(name: str) -> str:
    """The packaged static file ``name`` (one of :data:`ASSETS`)."""
    return resources.files("towerbench.report").joinpath("site_assets", name).read_text(encoding="utf-8")


def write_site(
    out_dir: str | Path,
    loaded: LoadedResults,
    grouped: Mapping[int, Groups] | Mapping[TableKey, Groups],
    rows: Sequence[Record],
    *,
    plot_files: Mapping[Any, Sequence[str]] | None = None,
    results_dir: str | Path | None = None,
    n_boot: int = stats.N_BOOTSTRAP,
    command: str = "",
    profile: ProfileFn | None = None,
    claims: Sequence[Mapping[str, Any] | Any] | None = None,
) -> list[Path]:
    """Write ``out_dir/site/index.html`` and its assets.

    Args:
        out_dir: The leaderboard's output directory (the page goes to its ``site`` sub-directory).
        loaded: The loaded results (provenance, and the named-query runs).
        grouped: ``{region: {variant: [records]}}`` of the frozen query sets, or ``{TableKey: ...}`` (one section
            per planning space and held-out tower of a region), in leaderboard order.
        rows: The regions' summary rows (:func:`~towerbench.report.tables.region_rows`), in order.
        plot_files: ``{key of grouped: [plot paths relative to out_dir]}``; the page links them from ``../``.
        results_dir: Where the ``results.jsonl`` files are, to find each trial's MCAP recording.
        n_boot: Bootstrap resamples of the named-query rows' intervals.
        command: The generation command shown in the provenance.
        profile: ``(s, manipulability)`` along a trial's path, or None where it cannot be computed.
        claims: Rows of the paper's claims table (mappings column → value, or dataclasses such as
            :class:`towerbench.report.claims.Claim`); the page shows the table only when rows are given.

    Returns:
        The written files: ``index.html``, then :data:`ASSETS`.
    """
    site = Path(out_dir) / SITE_DIR
    site.mkdir(parents=True, exist_ok=True)
    data = site_data(
        site,
        loaded,
        grouped,
        rows,
        plot_files=plot_files,
        results_dir=results_dir,
        n_boot=n_boot,
        command=command,
        profile=profile,
        claims=claims,
    )
    index = site / "index.html"
    index.write_text(render_html(data), encoding="utf-8", newline="\n")
    written = [index]
    for name in ASSETS:
        path = site / name
        path.write_text(asset_text(name), encoding="utf-8", newline="\n")
        written.append(path)
    log.info("wrote the leaderboard page %s (%d trials)", index, len(data["trials"]))
    return written
