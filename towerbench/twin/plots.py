"""The manipulability-along-path plot (the paper's Fig. 8b) for several planners on one query."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from towerbench import robot as rb
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem
from towerbench.queries import Query
from towerbench.twin.execution import SINGULAR_FRACTION, manipulability_profile
from towerbench.types import FloatArray
from towerbench.world import World

DEFAULT_PLANNERS = ("bbirrt", "rrt_star_connect", "bas_rrt_star_connect", "ompl_rrt_connect")


def manipulability_curves(
    query: Query,
    planners: Sequence[str] = DEFAULT_PLANNERS,
    region: int = 1,
    time_limit: float = 2.0,
    seed: int = 0,
    world: World | None = None,
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Plan ``query`` with each planner at its default stop rule within ``time_limit``; ``name → (s, C(q))``
    along the dense joint path (failures left out)."""
    own = world is None
    world = world or World(region)
    try:
        out = {}
        for name in planners:
            problem = make_problem(world.region.id, query, "task", world=world)
            res = make_planner(name).solve(problem, Budget(time_limit=time_limit), seed)
            if res.success:
                out[name] = manipulability_profile(problem.path_joints(res.path))
        return out
    finally:
        if own:
            world.close()


def plot_manipulability(
    curves: dict[str, tuple[FloatArray, FloatArray]],
    out: str | Path,
    title: str = "Test B: manipulability along the path",
) -> Path:
    """Write the Fig. 8b-style plot: ``C(q)/C_MAX`` against normalised path length, one line per planner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for name, (s, m) in curves.items():
        ax.plot(s, np.asarray(m) / rb.C_MAX, label=name, lw=1.4)
    ax.axhline(SINGULAR_FRACTION, color="red", ls="--", lw=1, label="singularity threshold")
    ax.set_xlabel("normalised path length")
    ax.set_ylabel("manipulability C(q) / C_MAX")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
