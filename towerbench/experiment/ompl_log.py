"""Write trial records as OMPL benchmark logs (the format ``ompl_benchmark_statistics`` parses).

``ompl_benchmark_statistics ompl_benchmark/*.log -d benchmark.db`` turns the logs into the SQLite database
that Planner Arena (plannerarena 1.0.1, ``plannerarena.org``) plots. OMPL's parser reads one experiment per
file and Planner Arena shows one *problem* (experiment name) at a time, so :func:`write_logs` writes one
log — one experiment — per (region, space, query): ``towerbench-region2-task-q3``, with ``region``,
``space``, ``query``, ``query name`` and ``query hash`` as experiment properties (Planner Arena's problem
parameters). Logs of several jobs (planners) into one database give each problem every planner's runs.

Run properties use OMPL's own metric names so Planner Arena pairs them with OMPL's planners; towerbench
extras follow. One unit per quantity across the run and progress tables:

* ``time``, ``first solution time``: s;
* ``memory``: MB (MiB, as OMPL), the peak resident-memory increase over the planner call
  (:func:`towerbench.experiment.trial.run_trial`);
* ``solution length`` and progress ``best cost``: the planning-space path length, as OMPL's path length
  objective (task space: m of straight tool travel; joint space: rad);
* ``cost``: the tool-tip path length along the executed motion in m (``cost_cm / 100``; the paper's Cost);
* ``solution clearance``: m; ``solution smoothness``: the paper's R (Σ squared joint steps, rad²; OMPL's own
  smoothness is an angle measure — same name, same "lower is better").

Progress is sampled as OMPL's benchmark progress thread does: one row every :data:`PROGRESS_INTERVAL_S`
of the run, carrying the best cost so far (NULL before the first solution), derived from the trial's
recorded improvement times.
"""

from __future__ import annotations

import bisect
import datetime as _dt
import json
import math
import os
import re
import shutil
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from towerbench.experiment.settings import PlannerSetting, setting_of, setting_suffixes

#: The ``status`` enum: OMPL's PlannerStatus values in OMPL's order, then towerbench's own.
STATUS_ENUM = (
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
    "Dense check failed",
)
_STATUS_INDEX = {
    "invalid_start": 1,
    "invalid_goal": 2,
    "timeout": 4,
    "approximate": 5,
    "exact": 6,
    "crash": 7,
    "no_path": 9,  # OMPL's "Infeasible"
    "dense_check_failed": 10,
}


def status_index(status: str) -> int:
    """Index of a towerbench status in :data:`STATUS_ENUM` (0 for anything unknown)."""
    return _STATUS_INDEX.get(status, 0)


def _polyline_length(points: Sequence[Sequence[float]] | None) -> float | None:
    if not points or len(points) < 2:
        return None
    return float(sum(math.dist(a, b) for a, b in zip(points[:-1], points[1:], strict=True)))


def _solution_length(r: dict[str, Any]) -> float | None:
    if not r.get("executable"):
        return None
    return r.get("joint_length_rad") if r.get("space") == "joint" else _polyline_length(r.get("ee_path"))


def _segments(r: dict[str, Any]) -> int | None:
    path = r.get("joint_path")
    return len(path) - 1 if r.get("executable") and path else None


def _ok(key: str) -> Callable[[dict[str, Any]], Any]:
    return lambda r: r.get(key) if r.get("executable") else None


#: (OMPL property "name TYPE", value from a trial record).
RUN_PROPERTIES: tuple[tuple[str, Callable[[dict[str, Any]], Any]], ...] = (
    ("time REAL", lambda r: r.get("time_s")),
    ("memory REAL", lambda r: r.get("memory_mb")),
    ("solved BOOLEAN", lambda r: bool(r.get("executable"))),
    ("status ENUM", lambda r: status_index(str(r.get("status")))),
    ("approximate solution BOOLEAN", lambda r: r.get("status") == "approximate"),
    ("correct solution BOOLEAN", lambda r: bool(r.get("executable"))),
    ("solution length REAL", _solution_length),
    ("solution smoothness REAL", _ok("smoothness")),
    ("solution clearance REAL", _ok("min_clearance_m")),
    ("solution segments INTEGER", _segments),
    ("graph states INTEGER", lambda r: sum(r.get("tree_sizes") or []) or None),
    ("collision checks INTEGER", lambda r: r.get("collision_checks")),
    ("motion checks INTEGER", lambda r: r.get("motion_checks")),
    ("iterations INTEGER", lambda r: r.get("iterations")),
    ("first solution time REAL", lambda r: r.get("first_solution_time_s")),
    ("cost REAL", lambda r: None if not r.get("executable") or r.get("cost_cm") is None else r["cost_cm"] / 100.0),
    ("joint length REAL", _ok("joint_length_rad")),
    ("min manipulability REAL", _ok("min_manipulability")),
    ("mean manipulability REAL", _ok("mean_manipulability")),
    ("query INTEGER", lambda r: r.get("query")),
    ("run INTEGER", lambda r: r.get("run")),
    ("trial seed INTEGER", lambda r: r.get("trial_seed")),
)
PROGRESS_PROPERTIES = ("time REAL", "best cost REAL")
#: Interval (s) of the periodic progress samples (OMPL's ``Benchmark::Request::timeBetweenUpdates``).
PROGRESS_INTERVAL_S = 0.01


def periodic_progress(
    improvements: Iterable[Sequence[float | None]] | None, time_s: float, interval: float = PROGRESS_INTERVAL_S
) -> list[tuple[float, float | None]]:
    """OMPL-style progress samples of one run: ``(t, best cost so far)`` at ``t = interval, 2·interval, …``.

    Args:
        improvements: ``(time_s, cost)`` of the run's improvements (the record's ``progress``).
        time_s: The run's duration; no sample is taken after it (as OMPL's thread stops with the planner).
        interval: Sampling interval (s).

    Returns:
        One sample per tick up to ``time_s``; the cost is None before the first solution.
    """
    if not interval > 0:
        raise ValueError(f"progress interval must be positive, got {interval}")
    events = sorted((float(t), float(c)) for t, c in (improvements or []) if t is not None and c is not None)
    times = [t for t, _ in events]
    best: list[float] = []
    for _, c in events:
        best.append(c if not best else min(best[-1], c))
    n = int(math.floor(float(time_s or 0.0) / interval + 1e-9))
    out: list[tuple[float, float | None]] = []
    for k in range(1, n + 1):
        t = round(k * interval, 9)
        i = _count_le(times, t)
        out.append((t, best[i - 1] if i else None))
    return out


def _count_le(sorted_values: Sequence[float], x: float) -> int:
    return bisect.bisect_right(sorted_values, x)


def _fmt(value: Any) -> str:
    """One log value: empty for missing (the parser stores NULL); booleans as 0/1."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    return str(value).replace(";", ",").replace("\n", " ")


def format_log(
    records: Iterable[dict[str, Any]],
    *,
    experiment: str,
    properties: dict[str, tuple[str, Any]] | None = None,
    seed: int = 0,
    time_limit: float = 0.0,
    memory_limit_mb: float = 0.0,
    host: str = "localhost",
    cpu: str | None = None,
    setup: str = "",
    version: str | None = None,
    started: _dt.datetime | None = None,
    total_time_s: float | None = None,
    progress_interval: float = PROGRESS_INTERVAL_S,
) -> str:
    """The text of one OMPL benchmark log (one experiment) of ``records`` (grouped by planner, in order).

    A planner run in several configurations (a parameter sweep, a changed budget) gives one OMPL planner
    per configuration, named by what differs (``bbirrt [refine_iterations=0]``), each with its own
    common properties.

    Args:
        records: Trial records (``results.jsonl`` objects).
        experiment: Experiment name.
        properties: Experiment properties ``{name: (TYPE, value)}`` (INTEGER, REAL, BOOLEAN, VARCHAR).
        seed: Base random seed of the experiment.
        time_limit: Seconds per run.
        memory_limit_mb: MB per run (0: none).
        host: Host name.
        cpu: CPU description (optional section).
        setup: Free text describing the setup (e.g. the resolved config).
        version: ``"<lib> version <x.y.z>"`` first line (the parser reads tokens 0 and -1 and needs
            ``version`` as token 1), e.g. ``"towerbench version 0.1.0"``.
        started: Start time (default now).
        total_time_s: Time spent collecting the data (default: sum of trial times).
        progress_interval: Interval of the periodic progress samples (s).
    """
    records = list(records)
    by_variant: dict[PlannerSetting, list[dict[str, Any]]] = {}
    for r in records:
        by_variant.setdefault(setting_of(r), []).append(r)
    # one OMPL planner per configuration, so a sweep's settings are never reported under one entry
    suffixes = setting_suffixes(by_variant)
    groups = {v.planner + suffixes[v]: runs for v, runs in by_variant.items()}
    started = started or _dt.datetime.now()
    total = sum(float(r.get("time_s") or 0.0) for r in records) if total_time_s is None else total_time_s
    runs_per_planner = {len(v) for v in groups.values()}
    out: list[str] = []
    if version:
        out.append(version)
    out.append(f"Experiment {'_'.join(experiment.split())}")  # the parser keeps only the last token
    props = properties or {}
    out.append(f"{len(props)} experiment properties")
    for name, (typ, value) in props.items():
        out.append(f"{name} {typ} = {_fmt(value)}")
    out.append(f"Running on {host}")
    out.append(f"Starting at {started.strftime('%Y-%m-%d %H:%M:%S')}")
    out += ["<<<|", *[ln for ln in setup.splitlines() if not ln.startswith("|>>>")], "|>>>"]
    if cpu:
        out += ["<<<|", cpu, "|>>>"]
    out.append(f"{int(seed)} is the random seed")
    out.append(f"{float(time_limit)!r} seconds per run")
    out.append(f"{float(memory_limit_mb)!r} MB per run")
    if len(runs_per_planner) == 1:
        out.append(f"{runs_per_planner.pop()} runs per planner")
    out.append(f"{float(total)!r} seconds spent to collect the data")
    out.append("1 enum type")
    out.append("status|" + "|".join(STATUS_ENUM))
    out.append(f"{len(groups)} planners")
    for name, runs in groups.items():
        out.append(name)
        params = runs[0].get("planner_params") or {}
        out.append(f"{len(params)} common properties")
        for k, v in sorted(params.items()):
            out.append(f"{k} = {json.dumps(v) if isinstance(v, (dict, list)) else _fmt(v)}")
        out.append(f"{len(RUN_PROPERTIES)} properties for each run")
        out += [p for p, _ in RUN_PROPERTIES]
        out.append(f"{len(runs)} runs")
        for r in runs:
            out.append("".join(f"{_fmt(get(r))}; " for _, get in RUN_PROPERTIES))
        if any(r.get("progress") for r in runs):  # periodic samples where the planner reports costs
            out.append(f"{len(PROGRESS_PROPERTIES)} progress properties for each run")
            out += list(PROGRESS_PROPERTIES)
            out.append(f"{len(runs)} runs")
            for r in runs:
                samples = periodic_progress(r.get("progress"), float(r.get("time_s") or 0.0), progress_interval)
                out.append("".join(f"{_fmt(t)},{_fmt(c)},;" for t, c in samples))
        out.append(".")
    return "\n".join(out) + "\n"


def write_log(path: str | Path, records: Iterable[dict[str, Any]], **kwargs: Any) -> Path:
    """Write :func:`format_log` of ``records`` to ``path`` (atomically); returns the path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(format_log(records, **kwargs), encoding="utf-8")
    tmp.replace(path)
    return path


def problem_key(record: dict[str, Any]) -> tuple[int, str, int]:
    """The (region, space, query) of a record: one OMPL experiment, one Planner Arena problem."""
    return int(record.get("region") or 0), str(record.get("space")), int(record.get("query") or 0)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


def write_logs(
    directory: str | Path,
    records: Iterable[dict[str, Any]],
    *,
    experiment: str,
    properties: dict[str, tuple[str, Any]] | None = None,
    **kwargs: Any,
) -> list[Path]:
    """Write one log per (region, space, query) of ``records`` into ``directory``, replacing it atomically.

    The experiment of query ``k`` is named ``<experiment>-q<k>``; its properties are ``properties`` plus
    ``region``, ``space``, ``query``, ``query name`` and ``query hash``. The logs are written to a
    temporary sibling directory that then replaces ``directory`` (logs of queries no longer in
    ``records`` do not survive; a failed write leaves the old directory).

    Args:
        directory: The output directory (e.g. ``<run dir>/ompl_benchmark``).
        records: Trial records.
        experiment: Experiment name prefix (whitespace becomes ``_``).
        properties: Common experiment properties ``{name: (TYPE, value)}``.
        **kwargs: Passed to :func:`format_log` (seed, time limit, host, setup, version, …).

    Returns:
        The written log files, in (region, space, query) order.
    """
    directory = Path(directory)
    groups: dict[tuple[int, str, int], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault(problem_key(r), []).append(r)
    tmp = directory.with_name(f".{directory.name}.tmp")
    old = directory.with_name(f".{directory.name}.old")
    for leftover in (tmp, old):
        if leftover.exists():
            shutil.rmtree(leftover)
    tmp.mkdir(parents=True)
    names = []
    try:
        for (region, space, query), runs in sorted(groups.items()):
            name = f"{'_'.join(experiment.split())}-q{query}"
            props = dict(properties or {})
            props.update(
                {
                    "region": ("INTEGER", region),
                    "space": ("VARCHAR", space),
                    "query": ("INTEGER", query),
                    "query name": ("VARCHAR", runs[0].get("query_name")),
                    "query hash": ("VARCHAR", runs[0].get("query_hash")),
                }
            )
            # a property without a value would be a line "name TYPE =" that OMPL's parser cannot split
            props = {k: v for k, v in props.items() if v[1] is not None}
            text = format_log(runs, experiment=name, properties=props, **kwargs)
            (tmp / f"{_safe(name)}.log").write_text(text, encoding="utf-8")
            names.append(f"{_safe(name)}.log")
        if directory.exists():
            os.replace(directory, old)
        os.replace(tmp, directory)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old.exists():
            shutil.rmtree(old, ignore_errors=True)
    return [directory / n for n in names]
