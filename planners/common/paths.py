"""Path utilities: length, joining two trees' branches, optional shortcutting.

The seed paper does not post-process its paths, so none of towerbench's own planners shortcut by
default; :func:`shortcut` (random smoothing) exists for experiments and is opt-in. The query screening has
its own deterministic counterparts, :func:`towerbench.queries.screening.greedy_shortcut` and
:func:`towerbench.queries.screening.metric_path_length` (the problem's metric).
"""

from __future__ import annotations

import numpy as np
from towerbench.planners.common.tree import Tree

from towerbench.planner import Deadline
from towerbench.problem_api import ProblemAPI
from towerbench.types import FloatArray


def path_length(path: FloatArray) -> float:
    """Euclidean length of a ``(k, dim)`` waypoint array (the planning-space metric)."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def join_trees(tree_start: Tree, i_start: int, tree_goal: Tree, i_goal: int) -> FloatArray:
    """Start-root … ``i_start`` then ``i_goal`` … goal-root: the path through a connection.

    Consecutive duplicate waypoints (a connection at a shared state) are removed.
    """
    a = tree_start.path(i_start)
    b = tree_goal.path(i_goal)[::-1]
    path = np.vstack([a, b])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0.0, axis=1)
    return path[keep]


def shortcut(
    path: FloatArray,
    problem: ProblemAPI,
    rng: np.random.Generator,
    iterations: int = 100,
    deadline: Deadline | None = None,
) -> FloatArray:
    """Random shortcutting (smoothing): replace the stretch between two random waypoints by a straight motion
    when that motion is valid and shorter. Not applied by default (the seed does not).

    Args:
        path: ``(k, dim)`` waypoints.
        problem: Checks the shortcut motions.
        rng: Random generator.
        iterations: Shortcut attempts.
        deadline: Polled before each attempt; at the deadline the path so far is returned.
    """
    path = np.asarray(path, dtype=float).copy()
    for _ in range(iterations):
        if len(path) < 3 or (deadline is not None and deadline.expired()):
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if problem.is_motion_valid(path[i], path[j]):
            path = np.vstack([path[: i + 1], path[j:]])
    return path
