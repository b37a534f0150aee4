"""The leaderboard: tables (Markdown, CSV) and plots from ``results.jsonl`` files.

``towerbench leaderboard results=DIR [out=DIR] [plots=true] [n_boot=2000] [site=true]`` reads every
``results.jsonl`` under ``results`` (recursively, in sorted path order), drops lines that are not valid
:data:`~towerbench.experiment.schema.TRIAL_SCHEMA` records (with a warning), deduplicates trials by their
identity (``trial_id``; the last occurrence in sorted path order wins, so the same trial read twice counts
once) and writes into ``out``::

    index.md            links to everything, overall provenance, the paper's Table 6 (reported only)
    leaderboard.csv     all regions, one row per (region, variant), raw numbers
    region<r>.md        the paper's Table 2–4 columns, extended columns, paper columns (†), provenance
    region<r>.csv       the same rows as region<r>.md, raw numbers
    plots/region<r>_{time,cost,anytime,manipulability}.png
    site/index.html     the same rows as a sortable, filterable web page with per-trial detail (site.py)

A row is a :class:`~towerbench.experiment.settings.PlannerSetting`: a planner in one space under one configuration,
so a parameter sweep gives one row per setting, labelled by what differs. Tables and plots use the same
rows (:mod:`towerbench.report.data` reads and groups, :mod:`towerbench.report.tables`
summarises and renders).

Markdown and CSV are byte-identical when regenerated from the same results with the same arguments:
no timestamps except those recorded in the results, fixed row order (:data:`~towerbench.report.paper.
PLANNER_ORDER`, then by name, space and configuration) and a fresh ``default_rng(0)`` per bootstrap
interval.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from towerbench import stats
from towerbench.errors import ConfigError
from towerbench.experiment.settings import PlannerSetting, setting_suffixes
from towerbench.report.data import (
    RESULTS_NAME,
    Groups,
    Record,
    TableKey,
    check_commits,
    commits,
    hosts,
    load_results,
    space_rank,
    successful_costs,
    tables_of,
)
from towerbench.report.pages import claim_items, render_index, render_region_markdown
from towerbench.report.site import write_site
from towerbench.report.tables import named_rows, region_rows, render_csv
from towerbench.robot import manipulability

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- plots
def manipulability_profile(rec: Record) -> tuple[np.ndarray, np.ndarray] | None:
    """``(s, manipulability)`` along a trial's joint path waypoints, ``s`` = normalised path length.

    Manipulability is recomputed at the ``joint_path`` waypoints (:func:`towerbench.robot.manipulability`).
    ``s`` is the cumulative tool-tip length (``ee_path``), else the joint-space length, normalised to [0, 1].
    """
    jp = rec.get("joint_path")
    if not jp or len(jp) < 2:
        return None
    q = np.asarray(jp, float)
    m = np.asarray(manipulability(q), float).reshape(-1)
    ee = rec.get("ee_path")
    pts = np.asarray(ee, float) if ee and len(ee) == len(q) else q
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s = s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(q))
    return s, m


def plot_labels(groups: Groups) -> dict[PlannerSetting, str]:
    """Legend labels of a region's rows: the table's planner label, plus the space where there are several."""
    suffixes = setting_suffixes(groups)
    spaces = {v.space for v in groups}
    return {v: v.planner + suffixes[v] + ("" if len(spaces) == 1 else f" [{v.space}]") for v in groups}


def write_region_plots(
    region: int, groups: Groups, plot_dir: Path, stem: str | None = None, title: str | None = None
) -> list[Path]:
    """Time/cost box plots, anytime curves and the manipulability profile of one table (one entry per row).

    Args:
        region: Region id.
        groups: The table's rows.
        plot_dir: Output directory.
        stem: File stem (default ``region<r>``; a planning space or tower variant has its own, :class:`TableKey`).
        title: Plot title prefix (default ``Region <r>``).
    """
    from towerbench.report import plots

    stem = stem or f"region{region}"
    name = title or f"Region {region}"
    lab = plot_labels(groups)
    out = [
        plots.box_plot(
            {lab[k]: [t["time_s"] for t in v] for k, v in groups.items()},
            "planning time (s)",
            f"{name}: planning time (all trials)",
            plot_dir / f"{stem}_time.png",
        ),
        plots.box_plot(
            {lab[k]: successful_costs(v) for k, v in groups.items()},
            "tool-tip path length (cm)",
            f"{name}: path cost (successful trials)",
            plot_dir / f"{stem}_cost.png",
        ),
    ]
    t_max = max(t["time_s"] for v in groups.values() for t in v)
    out.append(
        plots.anytime_plot(
            {lab[k]: [t["progress"] for t in v] for k, v in groups.items()},
            t_max,
            f"{name}: anytime cost (median over trials)",
            plot_dir / f"{stem}_anytime.png",
        )
    )
    # one query for all planners: the one solved by the most planners (ties: task space, lowest id)
    solved: dict[tuple[str, int], dict[PlannerSetting, Record]] = defaultdict(dict)
    for k, v in groups.items():
        for t in sorted(v, key=lambda t: (t["run"], t["seed"])):
            if t["executable"] and t.get("joint_path"):
                solved[(t["space"], t["query"])].setdefault(k, t)
    profiles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    title = f"{name}: manipulability along the path (no solved query)"
    if solved:
        space, query = max(solved, key=lambda sq: (len(solved[sq]), -space_rank(sq[0])[0], -sq[1]))
        for k, t in solved[(space, query)].items():
            prof = manipulability_profile(t)
            if prof is not None:
                profiles[lab[k]] = prof
        title = f"{name}, query {query} ({space} space): manipulability along the path"
    out.append(plots.manipulability_plot(profiles, title, plot_dir / f"{stem}_manipulability.png"))
    return out


# --------------------------------------------------------------------------- entry points
def write_leaderboard(
    results_dir: str | Path,
    out_dir: str | Path,
    *,
    make_plots: bool = True,
    n_boot: int = stats.N_BOOTSTRAP,
    command: str | None = None,
    site: bool = True,
    mixed_commits: bool = False,
) -> list[Path]:
    """Generate the leaderboard files from the results under ``results_dir`` into ``out_dir``.

    Args:
        results_dir: Directory searched recursively for ``results.jsonl``.
        out_dir: Output directory (created).
        make_plots: Also write the PNG plots.
        n_boot: Bootstrap resamples per confidence interval.
        command: The generation command recorded in the provenance (default: the equivalent CLI call).
        site: Also write the static web page ``out_dir/site/index.html`` (:mod:`towerbench.report.site`).
        mixed_commits: Merge results from different ``code_commit`` values (refused by default).

    Returns:
        The written files, in writing order.

    Raises:
        ConfigError: A bad argument, no results, or results from several commits without ``mixed_commits``.
    """
    if n_boot < 1:
        raise ConfigError(f"n_boot must be a positive integer, got {n_boot}")
    loaded = load_results(results_dir)
    check_commits(loaded.records, mixed_commits=mixed_commits)
    log.info(
        "merging %d trials from %d %s files; hosts: %s; commits: %s",
        len(loaded.records),
        len(loaded.files),
        RESULTS_NAME,
        ", ".join(str(h.get("hostname", "?")) for h in hosts(loaded.records)),
        ", ".join(f"{c} ({n} trials)" for c, n in commits(loaded.records).items()),
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if command is None:
        command = f"towerbench leaderboard results={results_dir} out={out_dir}"
        command += "" if make_plots else " plots=false"
        command += "" if n_boot == stats.N_BOOTSTRAP else f" n_boot={n_boot}"
        command += "" if site else " site=false"
        command += " mixed_commits=true" if mixed_commits else ""
    tables = tables_of(loaded.records)
    written: list[Path] = []
    all_rows: list[Record] = []
    plot_files: dict[TableKey, list[str]] = {}
    for key, groups in tables.items():
        rows = region_rows(key.region, groups, n_boot)
        for r in rows:
            r.update(table=key.stem, tower_variant=key.slice.tower_variant)
        all_rows += rows
        recs = [t for v in groups.values() for t in v]
        md = out / f"{key.stem}.md"
        text = render_region_markdown(key.region, rows, recs, loaded, command, n_boot, title=key.title)
        md.write_text(text, encoding="utf-8")
        cs = out / f"{key.stem}.csv"
        cs.write_text(render_csv(rows), encoding="utf-8")
        written += [md, cs]
        if make_plots:
            pngs = write_region_plots(key.region, groups, out / "plots", key.stem, key.title)
            plot_files[key] = [p.relative_to(out).as_posix() for p in pngs]
            written += pngs
    combined = out / "leaderboard.csv"
    combined.write_text(render_csv(all_rows), encoding="utf-8")
    index = out / "index.md"
    named = named_rows(loaded.records, n_boot=1)
    claim_list = claim_items(loaded.records, named)  # once, for index.md and the page
    text = render_index(list(tables), plot_files, loaded.records, loaded, command, named, claim_list)
    index.write_text(text, encoding="utf-8")
    written += [combined, index]
    if site:
        written += write_site(
            out,
            loaded,
            tables,
            all_rows,
            plot_files=plot_files,
            results_dir=results_dir,
            n_boot=n_boot,
            command=command,
            profile=manipulability_profile,
            claims=claim_list[0],
        )
    return written


def leaderboard_main(argv: Sequence[str]) -> int:
    """``towerbench leaderboard results=DIR [out=DIR] [plots=true] [n_boot=2000] [site=true] [mixed_commits=false]``.

    Returns:
        The exit status (0).
    """
    from towerbench.args import parse_overrides

    defaults = {"results": None, "out": "leaderboard", "plots": True, "n_boot": stats.N_BOOTSTRAP, "site": True}
    o = parse_overrides(argv, {**defaults, "mixed_commits": False})
    if o["results"] is None:
        raise ConfigError("missing required key: results=<directory with results.jsonl files>")
    if not isinstance(o["plots"], bool):
        raise ConfigError(f"plots must be true or false, got {o['plots']!r}")
    for key in ("site", "mixed_commits"):
        if not isinstance(o[key], bool):
            raise ConfigError(f"{key} must be true or false, got {o[key]!r}")
    try:
        n_boot = int(o["n_boot"])
    except (TypeError, ValueError) as err:
        raise ConfigError(f"n_boot must be an integer, got {o['n_boot']!r}") from err
    command = "towerbench leaderboard " + " ".join(argv)
    files = write_leaderboard(
        str(o["results"]),
        str(o["out"]),
        make_plots=o["plots"],
        n_boot=n_boot,
        command=command,
        site=o["site"],
        mixed_commits=o["mixed_commits"],
    )
    log.info("wrote %d files to %s", len(files), o["out"])
    return 0
