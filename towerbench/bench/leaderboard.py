"""The leaderboard: tables (Markdown, CSV) and plots from ``results.jsonl`` files.

``towerbench leaderboard results=DIR [out=DIR] [plots=true] [n_boot=2000]`` reads every
``results.jsonl`` under ``results`` (recursively, in sorted path order), drops lines that are not valid
:data:`~towerbench.bench.schema.TRIAL_SCHEMA` records (with a warning), deduplicates trials by
``(planner, region, query, run, space, seed)`` — the last occurrence in sorted path order wins, so a
re-run in a later (timestamped) multirun directory replaces the earlier one — and writes into ``out``::

    index.md            links to everything, overall provenance, the paper's Table 6 (reported only)
    leaderboard.csv     all regions, one row per (region, planner, space), raw numbers
    region<r>.md        the paper's Table 2–4 columns, extended columns, paper columns (†), provenance
    region<r>.csv       the same rows as region<r>.md, raw numbers
    plots/region<r>_{time,cost,anytime,manipulability}.png

Markdown and CSV are byte-identical when regenerated from the same results with the same arguments:
no timestamps except those recorded in the results, fixed row order (:data:`~towerbench.bench.paper.
PLANNER_ORDER`, then by name, then space) and a fresh ``default_rng(0)`` per bootstrap interval.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import io
import json
import logging
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from towerbench.bench import paper, stats
from towerbench.bench.config import NAMED_QUERIES
from towerbench.bench.schema import TRIAL_SCHEMA
from towerbench.errors import ConfigError

log = logging.getLogger(__name__)

#: Fields that identify one trial; duplicates by this key are dropped.
TRIAL_KEY: tuple[str, ...] = ("planner", "region", "query", "run", "space", "seed", "query_file")
RESULTS_NAME = "results.jsonl"
SPACE_ORDER = ("task", "joint")

Record = dict[str, Any]


# --------------------------------------------------------------------------- loading
@dataclass
class LoadedResults:
    """Deduplicated trial records and where they came from.

    Attributes:
        records: Valid, deduplicated records, sorted by :data:`TRIAL_KEY`.
        files: The ``results.jsonl`` files read, relative to the results directory, sorted.
        digest: SHA-256 over the files' relative paths and bytes (the inputs' fingerprint).
        n_lines: Non-blank lines read.
        n_invalid: Lines skipped (not JSON or not schema-valid).
        n_duplicates: Valid records dropped as duplicates of a later one.
    """

    records: list[Record]
    files: list[str] = field(default_factory=list)
    digest: str = ""
    n_lines: int = 0
    n_invalid: int = 0
    n_duplicates: int = 0


def trial_key(rec: Record) -> tuple[Any, ...]:
    """The deduplication key of a record."""
    return tuple(rec.get(k) for k in TRIAL_KEY)


def load_results(results_dir: str | Path) -> LoadedResults:
    """Read, validate and deduplicate every ``results.jsonl`` under ``results_dir``.

    Raises:
        ConfigError: The directory does not exist or holds no valid record.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise ConfigError(f"results directory {str(root)!r} does not exist")
    paths = sorted(root.rglob(RESULTS_NAME), key=lambda p: p.relative_to(root).as_posix())
    validator = jsonschema.Draft202012Validator(TRIAL_SCHEMA)
    digest = hashlib.sha256()
    by_key: dict[tuple[Any, ...], Record] = {}
    out = LoadedResults(records=[])
    n_valid = 0
    for path in paths:
        rel = path.relative_to(root).as_posix()
        data = path.read_bytes()
        digest.update(rel.encode() + b"\0" + data + b"\0")
        out.files.append(rel)
        for lineno, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
            if not line.strip():
                continue
            out.n_lines += 1
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as err:  # e.g. the torn last line of a killed run
                log.warning("%s:%d: not JSON (%s); skipped", rel, lineno, err.msg)
                out.n_invalid += 1
                continue
            errors = sorted(validator.iter_errors(rec), key=lambda e: list(e.path))
            if errors:
                log.warning("%s:%d: not a valid trial record (%s); skipped", rel, lineno, errors[0].message)
                out.n_invalid += 1
                continue
            n_valid += 1
            by_key[trial_key(rec)] = rec  # the later file (and line) wins
    out.n_duplicates = n_valid - len(by_key)
    out.records = [by_key[k] for k in sorted(by_key, key=_sortable_key)]
    out.digest = digest.hexdigest()
    if not out.records:
        raise ConfigError(f"no valid trial records in any {RESULTS_NAME} under {str(root)!r}")
    return out


def _sortable_key(key: tuple[Any, ...]) -> tuple[Any, ...]:
    planner, region, query, run, space, seed, query_file = key
    return (query_file or "", paper.planner_sort_key(planner), region, _space_rank(space), query, run, seed)


def _space_rank(space: str) -> tuple[int, str]:
    return (SPACE_ORDER.index(space) if space in SPACE_ORDER else len(SPACE_ORDER), space)


# --------------------------------------------------------------------------- statistics
def group_trials(records: Iterable[Record]) -> dict[int, dict[tuple[str, str], list[Record]]]:
    """Records of the regions' frozen query sets grouped as ``{region: {(planner, space): [records]}}``,
    groups in leaderboard order (runs on other query files, e.g. the named Tests A/B, are left out)."""
    groups: dict[int, dict[tuple[str, str], list[Record]]] = defaultdict(dict)
    for rec in records:
        if rec.get("query_file") is not None:
            continue
        groups[int(rec["region"])].setdefault((rec["planner"], rec["space"]), []).append(rec)
    return {
        r: dict(sorted(g.items(), key=lambda kv: (paper.planner_sort_key(kv[0][0]), _space_rank(kv[0][1]))))
        for r, g in sorted(groups.items())
    }


def successful_costs(trials: Sequence[Record]) -> list[float]:
    """Tool-tip path costs (cm) of the successful trials that have one."""
    return [t["cost_cm"] for t in trials if t["success"] and t["cost_cm"] is not None]


def summarize(
    region: int,
    planner: str,
    space: str,
    trials: Sequence[Record],
    reference: Sequence[Record] | None,
    n_boot: int = stats.N_BOOTSTRAP,
    seed: int = stats.BOOTSTRAP_SEED,
) -> Record:
    """One leaderboard row (raw numbers; NaN where undefined).

    Args:
        region: Region id (selects the paper's row).
        planner: Planner name.
        space: Planning space.
        trials: This planner's trials in this region and space.
        reference: The reference planner's trials in the same region and space (None if absent); the
            rank tests compare against them. For the reference planner itself pass ``trials``.
        n_boot: Bootstrap resamples.
        seed: Seed of each bootstrap interval's fresh generator.
    """
    times = [t["time_s"] for t in trials]
    costs = successful_costs(trials)
    n_success = sum(bool(t["success"]) for t in trials)
    time_ci = stats.bootstrap_mean_ci(times, np.random.default_rng(seed), n_boot)
    cost_ci = stats.bootstrap_mean_ci(costs, np.random.default_rng(seed), n_boot)
    is_ref = planner == paper.REFERENCE_PLANNER
    if is_ref or reference is None:
        p_time = p_cost = math.nan
    else:
        p_time = stats.mann_whitney_p(times, [t["time_s"] for t in reference])
        p_cost = stats.mann_whitney_p(costs, successful_costs(reference))
    pr = paper.paper_row(planner, region)
    return {
        **execution_summary(trials),
        "region": int(region),
        "algorithm": paper.display_name(planner),
        "planner": planner,
        "space": space,
        "trials": len(trials),
        "successes": n_success,
        "time_mean_s": stats.mean(times),
        "time_sd_s": stats.sample_sd(times),
        "cost_mean_cm": stats.mean(costs),
        "cost_sd_cm": stats.sample_sd(costs),
        "success_pct": 100.0 * n_success / len(trials) if trials else math.nan,
        "time_median_s": stats.median(times),
        "first_solution_mean_s": stats.mean([t["first_solution_time_s"] for t in trials]),
        "min_manipulability_mean": stats.mean([t["min_manipulability"] for t in trials]),
        "collision_checks_mean": stats.mean([t["collision_checks"] for t in trials]),
        "time_ci_low_s": time_ci[0],
        "time_ci_high_s": time_ci[1],
        "cost_ci_low_cm": cost_ci[0],
        "cost_ci_high_cm": cost_ci[1],
        "is_reference": is_ref,
        "p_time_vs_reference": p_time,
        "p_cost_vs_reference": p_cost,
        "paper_time_s": pr.time_s if pr else math.nan,
        "paper_time_sd_s": pr.time_sd_s if pr else math.nan,
        "paper_cost": pr.cost if pr else math.nan,
        "paper_cost_sd": pr.cost_sd if pr else math.nan,
        "paper_success_pct": pr.success_pct if pr else math.nan,
    }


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


def named_rows(records: Iterable[Record], n_boot: int = stats.N_BOOTSTRAP) -> list[Record]:
    """Rows of the named-query runs (``query_file=named``: the paper's Tests A/B), one per (query, planner)."""
    groups: dict[tuple[str, str, str], list[Record]] = {}
    for rec in records:
        if rec.get("query_file") == NAMED_QUERIES:
            groups.setdefault((rec.get("query_name", str(rec["query"])), rec["planner"], rec["space"]), []).append(rec)
    rows = []
    for (qname, planner, space), trials in sorted(
        groups.items(), key=lambda kv: (kv[0][0], paper.planner_sort_key(kv[0][1]), _space_rank(kv[0][2]))
    ):
        row = summarize(int(trials[0]["region"]), planner, space, trials, None, n_boot)
        row["query_name"] = qname
        paper_name = paper.display_name(planner).replace(" (stand-in)", "")
        row["paper_t6"] = paper.PAPER_TABLE6.get(paper_name) if qname == "test_a" else None
        rows.append(row)
    return rows


def _table6_cells(row: paper.PaperTestARow) -> list[str]:
    """The paper's Table 6 numbers of one algorithm: time, cost, planning and execution success."""
    ex = NA if row.execution_pct is None else f"{row.execution_pct:.0f}"
    return [f"{row.time_s:.2f}", f"{row.cost:.2f}", f"{row.success_pct:.0f}", ex]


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
        paper_cells = [NA] * 4 if r["paper_t6"] is None else _table6_cells(r["paper_t6"])
        outcomes = ", ".join(f"{k} {v}" for k, v in r["execution_reasons"].items()) or NA
        cells = [
            r["query_name"], r["algorithm"], str(r["trials"]), _fmt(".3f")(r["time_mean_s"]),
            _fmt(".2f")(r["cost_mean_cm"]), _fmt(".0f")(r["success_pct"]), _fmt(".0f")(r["execution_pct"]),
            outcomes, *paper_cells, f"`{r['planner']}`",
        ]
        out.append("| " + " | ".join(cells) + " |")
    out += [
        "",
        "Execution success: trials whose planned path, time-parameterised with TOPP-RA and executed with "
        "PyBullet position control, ran without contact, near-singular configuration (manipulability "
        "< 0.05 C_MAX) or tracking error > 0.02 rad, over all trials (a planning failure counts as an "
        "execution failure). Outcomes: of the executed paths.",
        "",
    ]
    return out


def region_rows(
    region: int,
    groups: dict[tuple[str, str], list[Record]],
    n_boot: int = stats.N_BOOTSTRAP,
    seed: int = stats.BOOTSTRAP_SEED,
) -> list[Record]:
    """Rows of one region, in leaderboard order."""
    rows = []
    for (planner, space), trials in groups.items():
        ref = groups.get((paper.REFERENCE_PLANNER, space))
        rows.append(summarize(region, planner, space, trials, ref, n_boot, seed))
    return rows


# --------------------------------------------------------------------------- rendering
NA = "n/a"
DASH = "—"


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


def _p(key: str) -> Callable[[Record], str]:
    def f(row: Record) -> str:
        return DASH if row["is_reference"] else _fmt(".3g")(row[key])

    return f


def _col(key: str, spec: str) -> Callable[[Record], str]:
    fmt = _fmt(spec)
    return lambda row: fmt(row[key])


#: Markdown columns: (header, cell renderer). The first six are the paper's Tables 2–4.
MD_COLUMNS: tuple[tuple[str, Callable[[Record], str]], ...] = (
    ("Algorithm", lambda r: r["algorithm"]),
    ("Time (s)", _col("time_mean_s", ".3f")),
    ("SD (s)", _col("time_sd_s", ".3f")),
    ("Cost (cm)", _col("cost_mean_cm", ".2f")),
    ("SD", _col("cost_sd_cm", ".2f")),
    ("SR (%)", _col("success_pct", ".1f")),
    ("Trials", _col("trials", "d")),
    ("Median time (s)", _col("time_median_s", ".3f")),
    ("First solution (s)", _col("first_solution_mean_s", ".3f")),
    ("Min manipulability", _col("min_manipulability_mean", ".4g")),
    ("Collision checks", _col("collision_checks_mean", ".0f")),
    ("Execution (%)", _col("execution_pct", ".0f")),
    ("Time 95 % CI (s)", _ci("time_ci_low_s", "time_ci_high_s", ".3f")),
    ("Cost 95 % CI (cm)", _ci("cost_ci_low_cm", "cost_ci_high_cm", ".2f")),
    ("p time vs BBI", _p("p_time_vs_reference")),
    ("p cost vs BBI", _p("p_cost_vs_reference")),
    ("Paper time (s) †", _col("paper_time_s", ".2f")),
    ("Paper SD (s) †", _col("paper_time_sd_s", ".2f")),
    ("Paper cost †", _col("paper_cost", ".2f")),
    ("Paper cost SD †", _col("paper_cost_sd", ".2f")),
    ("Paper SR (%) †", _col("paper_success_pct", ".0f")),
    ("Planner", lambda r: f"`{r['planner']}`"),
    ("Space", lambda r: r["space"]),
)

#: CSV columns (raw numbers, empty where undefined).
CSV_COLUMNS: tuple[str, ...] = (
    "region",
    "algorithm",
    "planner",
    "space",
    "trials",
    "successes",
    "time_mean_s",
    "time_sd_s",
    "cost_mean_cm",
    "cost_sd_cm",
    "success_pct",
    "time_median_s",
    "first_solution_mean_s",
    "min_manipulability_mean",
    "collision_checks_mean",
    "execution_pct",
    "time_ci_low_s",
    "time_ci_high_s",
    "cost_ci_low_cm",
    "cost_ci_high_cm",
    "p_time_vs_reference",
    "p_cost_vs_reference",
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


def _dict_line(d: dict[str, Any]) -> str:
    return ", ".join(f"{k}={d[k]}" for k in sorted(d)) or "(none recorded)"


def provenance_lines(records: Sequence[Record], loaded: LoadedResults, command: str) -> list[str]:
    """Markdown bullet lines: trials, machines, versions, inputs, command — all from the records."""
    hosts = sorted({json.dumps(r["host"], sort_keys=True, default=str) for r in records})
    versions: dict[str, set[str]] = defaultdict(set)
    for r in records:
        for k, v in r["versions"].items():
            versions[k].add(str(v))
    planners = sorted({r["planner"] for r in records}, key=paper.planner_sort_key)
    lines = [
        f"- Trials: {len(records)} ({len(planners)} planners; deduplicated by ({', '.join(TRIAL_KEY)}))",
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
) -> str:
    """The ``region<r>.md`` file: title, provenance, table, footnotes, planner parameters."""
    parts = [
        f"# Region {region}: measured planning results",
        "",
        "<!-- generated by `towerbench leaderboard`; do not edit by hand -->",
        "",
        *provenance_lines(records, loaded, command),
        "",
        markdown_table(rows),
        "Time: mean total planning time over all trials (SD: sample standard deviation). Cost: mean "
        "tool-tip path length (cm) over successful trials. SR: successful trials / trials. Min "
        "manipulability: mean of per-trial minima along the path. 95 % CI: percentile bootstrap of the "
        f"mean ({n_boot} resamples, a fresh `numpy.random.default_rng"
        f"({stats.BOOTSTRAP_SEED})` per interval). p: two-sided Mann–Whitney U test against "
        f"`{paper.REFERENCE_PLANNER}` in the same space, over all trials (time) and successful trials "
        "(cost); not corrected for multiple comparisons. n/a: undefined (no samples).",
        "",
        "(stand-in): an OMPL planner that substitutes for the paper's algorithm, which is not "
        "available; its paper columns are the substituted algorithm's.",
        "",
        paper.PAPER_FOOTNOTE,
        "",
        "## Planner parameters",
        "",
        *_params_lines(records),
        "",
    ]
    return "\n".join(parts)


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
    parts += ["", *render_named_table(named_rows(records))]
    parts += [
        "## Paper, Table 6 (Test A on the physical robot; reported, not measured here) †",
        "",
        "| Algorithm | Planning time (s) † | Path cost † | Planning success (%) † "
        "| Execution success (%) † |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, row in paper.PAPER_TABLE6.items():
        parts.append("| " + " | ".join([name, *_table6_cells(row)]) + " |")
    parts += ["", paper.PAPER_FOOTNOTE.replace("Tables 2–4", "Tables 2–4 and 6"), ""]
    return "\n".join(parts)


# --------------------------------------------------------------------------- plots
def _manipulability_fn() -> Callable[[np.ndarray], np.ndarray] | None:
    for module, attr in (
        ("towerbench.robot", "manipulability"),
        ("towerbench.robot.kinematics", "manipulability"),
    ):
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError):
            continue
    return None


def manipulability_profile(rec: Record) -> tuple[np.ndarray, np.ndarray] | None:
    """``(s, manipulability)`` along a trial's joint path waypoints, ``s`` = normalised path length.

    Manipulability comes from ``towerbench.robot.manipulability`` where importable, else from the
    record's ``manipulability_profile`` (values at the ``joint_path`` waypoints). ``s`` is the
    cumulative tool-tip length (``ee_path``), else the joint-space length, normalised to [0, 1].
    """
    jp = rec.get("joint_path")
    if not jp or len(jp) < 2:
        return None
    q = np.asarray(jp, float)
    fn = _manipulability_fn()
    if fn is not None:
        m = np.asarray(fn(q), float).reshape(-1)
    elif rec.get("manipulability_profile") and len(rec["manipulability_profile"]) == len(q):
        m = np.asarray(rec["manipulability_profile"], float)
    else:
        return None
    ee = rec.get("ee_path")
    pts = np.asarray(ee, float) if ee and len(ee) == len(q) else q
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s = s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(q))
    return s, m


def _label(planner: str, space: str, spaces: set[str]) -> str:
    return planner if len(spaces) == 1 else f"{planner} [{space}]"


def write_region_plots(
    region: int, groups: dict[tuple[str, str], list[Record]], plot_dir: Path
) -> list[Path]:
    """Time/cost box plots, anytime curves and the manipulability profile of one region."""
    from towerbench.bench import plots

    spaces = {s for _, s in groups}
    lab = {k: _label(k[0], k[1], spaces) for k in groups}
    out = [
        plots.box_plot(
            {lab[k]: [t["time_s"] for t in v] for k, v in groups.items()},
            "planning time (s)",
            f"Region {region}: planning time (all trials)",
            plot_dir / f"region{region}_time.png",
        ),
        plots.box_plot(
            {lab[k]: successful_costs(v) for k, v in groups.items()},
            "tool-tip path length (cm)",
            f"Region {region}: path cost (successful trials)",
            plot_dir / f"region{region}_cost.png",
        ),
    ]
    t_max = max(t["time_s"] for v in groups.values() for t in v)
    out.append(
        plots.anytime_plot(
            {lab[k]: [t["progress"] for t in v] for k, v in groups.items()},
            t_max,
            f"Region {region}: anytime cost (median over trials)",
            plot_dir / f"region{region}_anytime.png",
        )
    )
    # one query for all planners: the one solved by the most planners (ties: task space, lowest id)
    solved: dict[tuple[str, int], dict[tuple[str, str], Record]] = defaultdict(dict)
    for k, v in groups.items():
        for t in sorted(v, key=lambda t: (t["run"], t["seed"])):
            if t["success"] and t.get("joint_path"):
                solved[(t["space"], t["query"])].setdefault(k, t)
    profiles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    title = f"Region {region}: manipulability along the path (no solved query)"
    if solved:
        space, query = max(solved, key=lambda sq: (len(solved[sq]), -_space_rank(sq[0])[0], -sq[1]))
        for k, t in solved[(space, query)].items():
            prof = manipulability_profile(t)
            if prof is not None:
                profiles[lab[k]] = prof
        title = f"Region {region}, query {query} ({space} space): manipulability along the path"
    out.append(plots.manipulability_plot(profiles, title, plot_dir / f"region{region}_manipulability.png"))
    return out


# --------------------------------------------------------------------------- entry points
def write_leaderboard(
    results_dir: str | Path,
    out_dir: str | Path,
    *,
    make_plots: bool = True,
    n_boot: int = stats.N_BOOTSTRAP,
    command: str | None = None,
) -> list[Path]:
    """Generate the leaderboard files from the results under ``results_dir`` into ``out_dir``.

    Args:
        results_dir: Directory searched recursively for ``results.jsonl``.
        out_dir: Output directory (created).
        make_plots: Also write the PNG plots.
        n_boot: Bootstrap resamples per confidence interval.
        command: The generation command recorded in the provenance (default: the equivalent CLI call).

    Returns:
        The written files, in writing order.
    """
    if n_boot < 1:
        raise ConfigError(f"n_boot must be a positive integer, got {n_boot}")
    loaded = load_results(results_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if command is None:
        command = f"towerbench leaderboard results={results_dir} out={out_dir}"
        command += "" if make_plots else " plots=false"
        command += "" if n_boot == stats.N_BOOTSTRAP else f" n_boot={n_boot}"
    grouped = group_trials(loaded.records)
    written: list[Path] = []
    all_rows: list[Record] = []
    plot_files: dict[int, list[str]] = {}
    for region, groups in grouped.items():
        rows = region_rows(region, groups, n_boot)
        all_rows += rows
        recs = [t for v in groups.values() for t in v]
        md = out / f"region{region}.md"
        md.write_text(render_region_markdown(region, rows, recs, loaded, command, n_boot), encoding="utf-8")
        cs = out / f"region{region}.csv"
        cs.write_text(render_csv(rows), encoding="utf-8")
        written += [md, cs]
        if make_plots:
            pngs = write_region_plots(region, groups, out / "plots")
            plot_files[region] = [p.relative_to(out).as_posix() for p in pngs]
            written += pngs
    combined = out / "leaderboard.csv"
    combined.write_text(render_csv(all_rows), encoding="utf-8")
    index = out / "index.md"
    index.write_text(
        render_index(list(grouped), plot_files, loaded.records, loaded, command), encoding="utf-8"
    )
    written += [combined, index]
    return written


def leaderboard_main(argv: Sequence[str]) -> int:
    """``towerbench leaderboard results=DIR [out=DIR] [plots=true] [n_boot=2000]``; returns the status."""
    from towerbench.cli import parse_overrides

    o = parse_overrides(
        argv, {"results": None, "out": "leaderboard", "plots": True, "n_boot": stats.N_BOOTSTRAP}
    )
    if o["results"] is None:
        raise ConfigError("missing required key: results=<directory with results.jsonl files>")
    if not isinstance(o["plots"], bool):
        raise ConfigError(f"plots must be true or false, got {o['plots']!r}")
    try:
        n_boot = int(o["n_boot"])
    except (TypeError, ValueError) as err:
        raise ConfigError(f"n_boot must be an integer, got {o['n_boot']!r}") from err
    command = "towerbench leaderboard " + " ".join(argv)
    files = write_leaderboard(
        str(o["results"]), str(o["out"]), make_plots=o["plots"], n_boot=n_boot, command=command
    )
    log.info("wrote %d files to %s", len(files), o["out"])
    return 0
