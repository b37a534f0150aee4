"""Write trial records as an OMPL benchmark log (the format ``ompl_benchmark_statistics`` parses).

``ompl_benchmark_statistics benchmark.log -d benchmark.db`` turns the log into the SQLite database that
Planner Arena (plannerarena.org) plots. Run properties use OMPL's own metric names so Planner Arena pairs
them with OMPL's planners; towerbench extras follow. Units: ``time`` in s, ``solution length`` in the
planning space's units (task: m, joint: rad), ``solution clearance`` in m, ``cost`` the tool-tip path
length in cm (the paper's "Cost", as in ``results.jsonl``), ``solution smoothness`` the paper's R
(Σ squared joint steps, rad²; OMPL's own smoothness is an angle measure — same name, same "lower is
better").
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from towerbench.bench.variants import Variant, variant_of, variant_suffixes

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
    if not r.get("success"):
        return None
    return r.get("joint_length_rad") if r.get("space") == "joint" else _polyline_length(r.get("ee_path"))


def _segments(r: dict[str, Any]) -> int | None:
    path = r.get("joint_path")
    return len(path) - 1 if r.get("success") and path else None


def _ok(key: str) -> Callable[[dict[str, Any]], Any]:
    return lambda r: r.get(key) if r.get("success") else None


#: (OMPL property "name TYPE", value from a trial record).
RUN_PROPERTIES: tuple[tuple[str, Callable[[dict[str, Any]], Any]], ...] = (
    ("time REAL", lambda r: r.get("time_s")),
    ("solved BOOLEAN", lambda r: bool(r.get("success"))),
    ("status ENUM", lambda r: status_index(str(r.get("status")))),
    ("approximate solution BOOLEAN", lambda r: r.get("status") == "approximate"),
    ("correct solution BOOLEAN", lambda r: bool(r.get("success"))),
    ("solution length REAL", _solution_length),
    ("solution smoothness REAL", _ok("smoothness")),
    ("solution clearance REAL", _ok("min_clearance_m")),
    ("solution segments INTEGER", _segments),
    ("graph states INTEGER", lambda r: sum(r.get("tree_sizes") or []) or None),
    ("collision checks INTEGER", lambda r: r.get("collision_checks")),
    ("motion checks INTEGER", lambda r: r.get("motion_checks")),
    ("iterations INTEGER", lambda r: r.get("iterations")),
    ("first solution time REAL", lambda r: r.get("first_solution_time_s")),
    ("cost REAL", _ok("cost_cm")),
    ("joint length REAL", _ok("joint_length_rad")),
    ("min manipulability REAL", _ok("min_manipulability")),
    ("mean manipulability REAL", _ok("mean_manipulability")),
    ("query INTEGER", lambda r: r.get("query")),
    ("run INTEGER", lambda r: r.get("run")),
    ("trial seed INTEGER", lambda r: r.get("trial_seed")),
)
PROGRESS_PROPERTIES = ("time REAL", "best cost REAL")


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
) -> str:
    """The text of an OMPL benchmark log of ``records`` (grouped by planner, in order of appearance).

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
    """
    records = list(records)
    by_variant: dict[Variant, list[dict[str, Any]]] = {}
    for r in records:
        by_variant.setdefault(variant_of(r), []).append(r)
    # one OMPL planner per configuration, so a sweep's settings are never reported under one entry
    suffixes = variant_suffixes(by_variant)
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
        if any(r.get("progress") for r in runs):
            out.append(f"{len(PROGRESS_PROPERTIES)} progress properties for each run")
            out += list(PROGRESS_PROPERTIES)
            out.append(f"{len(runs)} runs")
            for r in runs:
                samples, last_t = [], None
                for t, c in r.get("progress") or []:
                    if t is None or t == last_t:  # (runid, time) is the table's primary key
                        continue
                    last_t = t
                    samples.append(f"{_fmt(float(t))},{_fmt(None if c is None else float(c))},;")
                out.append("".join(samples))
        out.append(".")
    return "\n".join(out) + "\n"


def write_log(path: str | Path, records: Iterable[dict[str, Any]], **kwargs: Any) -> Path:
    """Write :func:`format_log` of ``records`` to ``path`` (atomically); returns the path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(format_log(records, **kwargs), encoding="utf-8")
    tmp.replace(path)
    return path
