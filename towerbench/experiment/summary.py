"""The per-job summary of ``towerbench run``: success rate and time/cost statistics per planner setting."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

INVALID_STATUSES = ("invalid_start", "invalid_goal")


def summarize(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (planner, space): trial counts, success rate and time/cost statistics.

    Time and cost are over successful trials (the paper's tables); trials of invalid queries are
    counted apart and left out of the success rate.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["planner"], r["space"]), []).append(r)
    rows = []
    for (planner, space), rs in groups.items():
        valid = [r for r in rs if r["status"] not in INVALID_STATUSES]
        ok = [r for r in valid if r["executable"]]
        times = [float(r["time_s"]) for r in ok]
        costs = [float(r["cost_cm"]) for r in ok if r.get("cost_cm") is not None]

        def sd(xs: list[float]) -> float | None:
            return statistics.stdev(xs) if len(xs) > 1 else (0.0 if xs else None)

        rows.append(
            {
                "planner": planner,
                "space": space,
                "trials": len(valid),
                "invalid": len(rs) - len(valid),
                "sr": 100.0 * len(ok) / len(valid) if valid else None,
                "geo_sr": 100.0 * sum(bool(r["geometric_success"]) for r in valid) / len(valid) if valid else None,
                "time": statistics.fmean(times) if times else None,
                "time_sd": sd(times),
                "time_median": statistics.median(times) if times else None,
                "cost": statistics.fmean(costs) if costs else None,
                "cost_sd": sd(costs),
            }
        )
    return rows


def format_summary(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table of :func:`summarize` rows."""
    cols = [
        ("Planner", "planner", "{}"),
        ("Space", "space", "{}"),
        ("N", "trials", "{}"),
        ("Invalid", "invalid", "{}"),
        ("Time (s)", "time", "{:.3f}"),
        ("SD (s)", "time_sd", "{:.3f}"),
        ("Median (s)", "time_median", "{:.3f}"),
        ("Cost (cm)", "cost", "{:.2f}"),
        ("SD", "cost_sd", "{:.2f}"),
        ("SR (%)", "sr", "{:.1f}"),
        ("Geometric SR (%)", "geo_sr", "{:.1f}"),
    ]
    table = [[h for h, _, _ in cols]]
    for row in rows:
        table.append(["-" if row[k] is None else f.format(row[k]) for _, k, f in cols])
    widths = [max(len(line[i]) for line in table) for i in range(len(cols))]
    lines = [
        "  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(line, widths, strict=True)))
        for line in table
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + (
        "\n(time and cost over successful trials; SR: executable success — collision-free, at or above the"
        " manipulability threshold along the dense motion, no IK branch flip — over valid queries;"
        " Geometric SR: collision-free only)\n"
    )
