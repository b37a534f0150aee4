"""The manipulability-along-path plot (the paper's Fig. 8b) and its minima table, for several planners on one query."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from towerbench import robot as rb
from towerbench.execution import SINGULAR_FRACTION, execution_modes, manipulability_profile
from towerbench.experiment.trial import Collect, TrialOutcome, fixed, run_trials
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem
from towerbench.problem_api import ProblemAPI
from towerbench.queries.model import Query
from towerbench.types import FloatArray
from towerbench.world import World

DEFAULT_PLANNERS = ("bbirrt", "rrt_star_connect", "bas_rrt_star_connect", "ompl_rrt_connect")
#: The planners of ``docs/twin_figures.py fig8b``: the paper's five methods (with stand-ins), OMPL RRTConnect, A*.
FIG8B_PLANNERS = (
    "bbirrt",
    "bas_rrt_star_connect",
    "rrt_star_connect",
    "ompl_prm_star",
    "ompl_bit_star",
    "ompl_rrt_connect",
    "a_star",
)
#: Runs of the minima table (the plot shows the first); each enters its trial seed with the base seed.
FIG8B_RUNS = (0, 1, 2, 3, 4)


@dataclass(frozen=True)
class Fig8bRun:
    """One planned path on the query: its dense manipulability profile and its simulated executions.

    Attributes:
        s: Normalised joint arc length of the dense path.
        manipulability: ``C(q)`` along it (absolute).
        executed: Dense-tracking execution succeeded (None: not executed).
        reason: Its reason.
        executed_waypoints: Joint-waypoint execution succeeded (None: not executed).
        reason_waypoints: Its reason.
    """

    s: FloatArray
    manipulability: FloatArray
    executed: bool | None = None
    reason: str | None = None
    executed_waypoints: bool | None = None
    reason_waypoints: str | None = None

    @property
    def min_fraction(self) -> float:
        """Smallest ``C(q) / C_MAX`` along the dense path."""
        return float(np.min(self.manipulability) / rb.C_MAX)


def _fig8b_collector(world: World, execute: bool) -> Collect:
    """What :func:`fig8b_runs` keeps of a trial, computed in the process that ran it (OMPL's: a fork)."""

    def collect(problem: ProblemAPI, outcome: TrialOutcome) -> Fig8bRun | None:
        res = outcome.result
        if not outcome.success or res is None or res.path is None:
            return None
        path = np.asarray(res.path, float)
        s, m = manipulability_profile(problem.path_joints(path))  # type: ignore[attr-defined]
        if not execute:
            return Fig8bRun(s, m)
        ex = execution_modes(world, problem, path)
        return Fig8bRun(
            s, m, ex["executed"], ex["execution_reason"], ex["executed_waypoints"], ex["execution_reason_waypoints"]
        )

    return collect


def fig8b_runs(
    query: Query,
    planners: Sequence[str] = FIG8B_PLANNERS,
    runs: Sequence[int] = FIG8B_RUNS,
    region: int = 1,
    time_limit: float = 2.0,
    space: str = "task",
    execute: bool = True,
    world: World | None = None,
    seed: int = 0,
    query_index: int | None = None,
) -> dict[str, list[Fig8bRun | None]]:
    """Plan ``query`` with each planner and run at its default stop rule within ``time_limit``.

    The trials are :func:`~towerbench.experiment.trial.run_trials`'s: run ``k`` of a planner is seeded by
    ``trial_seed(seed, region, query_index, k)``, as ``towerbench run`` seeds its trials, and OMPL's planners run
    in fresh processes.

    Args:
        query: The query.
        planners: Registered planner names.
        runs: Run numbers.
        region: Region (when ``world`` is None).
        time_limit: Seconds per trial.
        space: Planning space.
        execute: Execute every path in both modes (:func:`towerbench.execution.execution_modes`).
        world: The world (default: one of ``region``, closed afterwards).
        seed: Base seed.
        query_index: The query number in the trial seeds (default ``query.id``). The leaderboard's named sweep
            (``query_file=named``) numbers the named queries by their place in the named file: with that index
            and ``seed=0`` these are its trials.

    Returns:
        ``planner → [run per run number]``, None where planning failed (geometrically, or a crash).
    """
    own = world is None
    world = world or World(region)
    try:
        names = list(planners)
        problem = make_problem(world.region.id, query, space, world=world)  # no per-trial state: shared
        out: dict[str, list[Fig8bRun | None]] = {name: [] for name in names}
        trials = run_trials(
            {name: lambda name=name: make_planner(name) for name in names},
            {int(query.id if query_index is None else query_index): fixed(problem)},
            list(runs),
            budget=Budget(time_limit=time_limit),
            seed=seed,
            region=int(world.region.id),
            collect=_fig8b_collector(world, execute),
        )
        for trial in trials:  # run → planner order; each planner's list stays in run order
            out[trial.key.planner].append(trial.collected)
        return out
    finally:
        if own:
            world.close()


def minima_table(runs: dict[str, list[Fig8bRun | None]]) -> str:
    """Markdown: per planner the dense-path minimum of ``C/C_MAX`` per run, how many dip below the threshold,
    and how many executions succeeded in each mode."""
    n = max(len(v) for v in runs.values())
    head = [
        "Planner",
        *[f"run {k}" for k in range(n)],
        f"below {SINGULAR_FRACTION}",
        "Executed (dense)",
        "Executed (waypoints)",
        "Outcomes (dense / waypoints)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (n + 3) + "---|"]
    for name, rs in runs.items():
        ok = [r for r in rs if r is not None]
        mins = ["fail" if r is None else f"{r.min_fraction:.3f}" for r in rs]
        below = sum(r.min_fraction < SINGULAR_FRACTION for r in ok)
        dense = sum(bool(r.executed) for r in ok)
        wp = sum(bool(r.executed_waypoints) for r in ok)
        reasons = "; ".join(f"{r.reason} / {r.reason_waypoints}" for r in ok if r.executed is not None) or "—"
        lines.append(
            "| "
            + " | ".join(
                [f"`{name}`", *mins, f"{below} of {len(ok)}", f"{dense} of {len(rs)}", f"{wp} of {len(rs)}", reasons]
            )
            + " |"
        )
    return "\n".join(lines)


def plot_manipulability(
    curves: dict[str, tuple[FloatArray, FloatArray] | Fig8bRun],
    out: str | Path,
    title: str = "Test B: manipulability along the path",
) -> Path:
    """Write the Fig. 8b-style plot: ``C(q)/C_MAX`` against normalised path length, one line per planner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    for k, (name, c) in enumerate(curves.items()):
        s, m = (c.s, c.manipulability) if isinstance(c, Fig8bRun) else c
        # the first curve (the proposed method) wide and translucent underneath: a curve on top stays visible
        style = {"lw": 3.2, "alpha": 0.45, "zorder": 1} if k == 0 else {"lw": 1.3, "zorder": 2}
        ax.plot(s, np.asarray(m) / rb.C_MAX, label=name, **style)
    ax.axhline(SINGULAR_FRACTION, color="red", ls="--", lw=1, label="singularity threshold")
    ax.set_xlabel("normalised path length")
    ax.set_ylabel("manipulability C(q) / C_MAX")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
