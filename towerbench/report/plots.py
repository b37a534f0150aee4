"""Leaderboard plots (PNG via matplotlib's Agg canvas; no pyplot, so no global figure state).

* :func:`box_plot` — per-planner distribution of a per-trial metric (time, cost).
* :func:`anytime_plot` — median best cost over trials against time, from each trial's ``progress``
  series, step-interpolated (a trial without a solution yet counts as infinite cost).
* :func:`manipulability_plot` — manipulability along the path against normalised path length, one
  curve per planner for one query (the paper's Fig. 8b).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: PNG metadata: no software/version stamp, so the files depend only on the data and matplotlib.
_PNG_METADATA = {"Software": None}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata=_PNG_METADATA)
    return path


def box_plot(data: Mapping[str, Sequence[float]], ylabel: str, title: str, path: Path) -> Path:
    """Box plot of one metric per label (labels in mapping order); empty series are shown as gaps.

    Args:
        data: Label -> per-trial values.
        ylabel: Y-axis label (with unit).
        title: Figure title.
        path: Output PNG.
    """
    labels = list(data)
    fig = Figure(figsize=(max(5.0, 0.9 * len(labels) + 2.0), 4.0), layout="constrained")
    ax = fig.add_subplot()
    series = [np.asarray([v for v in data[k] if v is not None and np.isfinite(v)], float) for k in labels]
    pos = [i + 1 for i, s in enumerate(series) if len(s)]
    if pos:
        ax.boxplot([s for s in series if len(s)], positions=pos, widths=0.6, showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
    ax.set_xlim(0.4, len(labels) + 0.6)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def step_best_cost(progress: Sequence[Sequence[float]], grid: np.ndarray) -> np.ndarray:
    """Best cost of one trial on a time grid: the last recorded cost at or before each time (inf before).

    Args:
        progress: ``[(time_s, best_cost), ...]`` (any order; the running minimum is used).
        grid: Times (s), ascending.
    """
    out = np.full(len(grid), np.inf)
    if not progress:
        return out
    p = np.asarray(progress, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return out
    p = p[np.argsort(p[:, 0], kind="stable")]
    best = np.minimum.accumulate(p[:, 1])
    idx = np.searchsorted(p[:, 0], grid, side="right") - 1
    ok = idx >= 0
    out[ok] = best[idx[ok]]
    return out


def anytime_plot(
    data: Mapping[str, Sequence[Sequence[Sequence[float]]]],
    t_max: float,
    title: str,
    path: Path,
    n_grid: int = 200,
) -> Path:
    """Median best cost over trials vs time for each label.

    Args:
        data: Label -> list of per-trial ``progress`` series.
        t_max: Right end of the time axis (s).
        title: Figure title.
        path: Output PNG.
        n_grid: Number of time samples (log-spaced).
    """
    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    firsts = [p[0][0] for series in data.values() for p in series if p and p[0][0] > 0]
    t_min = max(min(firsts, default=1e-3) * 0.8, 1e-6)
    t_max = max(float(t_max), t_min * 10)
    grid = np.geomspace(t_min, t_max, n_grid)
    drawn = 0
    for label, series in data.items():
        if not series:
            continue
        curves = np.stack([step_best_cost(p, grid) for p in series])
        med = np.median(curves, axis=0)  # inf while fewer than half the trials have a solution
        if np.isfinite(med).any():
            ax.step(grid, np.where(np.isfinite(med), med, np.nan), where="post", label=label)
            drawn += 1
    ax.set_xscale("log")
    ax.set_xlabel("planning time (s)")
    ax.set_ylabel("median best cost (planner metric, as recorded)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=7)
    return _save(fig, path)


def manipulability_plot(data: Mapping[str, tuple[Sequence[float], Sequence[float]]], title: str, path: Path) -> Path:
    """Manipulability vs normalised path length, one curve per label.

    Args:
        data: Label -> ``(s, manipulability)`` with ``s`` in [0, 1].
        title: Figure title.
        path: Output PNG.
    """
    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for label, (s, m) in data.items():
        ax.plot(s, m, marker=".", markersize=3, label=label)
    ax.set_xlabel("normalised path length")
    ax.set_ylabel("manipulability sqrt(det(J Jᵀ))")
    ax.set_xlim(0.0, 1.0)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if data:
        ax.legend(fontsize=7)
    return _save(fig, path)
