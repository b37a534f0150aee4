"""Single-tree Informed RRT* (Gammell et al. 2014), the seed's "Informed RRT*" baseline.

It shares the tree (:class:`~towerbench.planners.common.tree.Tree`), RRT* extend/rewire
(:class:`~towerbench.planners.common.rrt_star_connect_core.RRTStarOps`), informed sampler and pruning with
BBI-RRT* Connect. One tree grows from the start; a node within ``step_size`` of the goal with a valid
motion to it adds the goal as a node, which later rewiring (and any closer node) can only make
cheaper. Before the first solution samples are uniform with ``goal_bias``; after it they are uniform
in the informed ellipsoid, and the tree is pruned when the best cost drops by ``prune_threshold``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from towerbench.planners.common.informed import InformedSampler, prunable
from towerbench.planners.common.paths import path_length
from towerbench.planners.common.rrt_star_connect_core import (
    GAMMA,
    GOAL_BIAS,
    ITER_MAX,
    PRUNE_THRESHOLD,
    REWIRE_RADIUS,
    STEP_SIZE,
    make_ops,
)
from towerbench.planners.common.tree import Tree

from towerbench.planner import Deadline, Param, Planner, PlanResult, Status
from towerbench.problem_api import SPACES, ProblemAPI
from towerbench.types import ProgressCallback


class InformedRRTStar(Planner):
    """Informed RRT* (single tree, path-length objective)."""

    name: ClassVar[str] = "informed_rrt_star"
    spaces: ClassVar[tuple[str, ...]] = SPACES
    defaults: ClassVar[dict[str, Any]] = {
        # single tree: needs more iterations than the bidirectional planners for a first solution
        "iter_max": 1000,
        "step_size": None,
        "goal_bias": 0.05,
        "rewire_radius": None,
        "gamma": None,
        "prune_threshold": 0.05,
        "informed": True,
    }
    params_spec: ClassVar[dict[str, Param]] = {
        "iter_max": ITER_MAX,
        "step_size": STEP_SIZE,
        "goal_bias": GOAL_BIAS,
        "rewire_radius": REWIRE_RADIUS,
        "gamma": GAMMA,
        "prune_threshold": PRUNE_THRESHOLD,
        "informed": Param(bool, doc="switch: informed sampling and pruning after the first solution"),
    }

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        p = self.params
        budget = deadline.budget
        start = np.asarray(problem.start, dtype=float)
        goal = np.asarray(problem.goal, dtype=float)
        lower = np.asarray(problem.lower, dtype=float)
        upper = np.asarray(problem.upper, dtype=float)
        ops = make_ops(problem, p, kinematics=False, deadline=deadline)
        step = ops.step
        tree = Tree(start, target=goal)
        sampler = InformedSampler(start, goal, lower, upper, deadline=deadline)
        goal_bias = float(p["goal_bias"])
        max_iter = budget.iteration_cap(p["iter_max"])
        goal_idx = -1
        best_cost = math.inf
        last_prune_cost = math.inf
        first_time: float | None = None
        progress_log: list[tuple[float, float]] = []
        ellipsoid: dict[str, Any] | None = None
        it = 0
        while True:
            if max_iter is not None and it >= max_iter:
                break
            if deadline.expired():
                break
            it += 1
            if p["informed"] and goal_idx >= 0:
                x_rand = sampler.sample(best_cost, rng)
                ellipsoid = sampler.describe(best_cost)
            elif goal_bias > 0.0 and rng.random() < goal_bias:
                x_rand = goal.copy()
            else:
                x_rand = rng.uniform(lower, upper)
            new, reached = ops.extend(tree, tree.nearest(x_rand), x_rand)
            if new < 0:
                continue
            d_goal = float(np.linalg.norm(tree.x[new] - goal))
            if goal_idx < 0:
                if reached and d_goal == 0.0:
                    goal_idx = new
                elif d_goal <= step and problem.is_motion_valid(tree.x[new], goal):
                    goal_idx = tree.add(goal, new, tree.cost[new] + d_goal)
            elif new != goal_idx and tree.cost[new] + d_goal < tree.cost[goal_idx] and d_goal <= step:
                if problem.is_motion_valid(tree.x[new], goal):
                    tree.rewire(goal_idx, new, tree.cost[new] + d_goal)
            if goal_idx >= 0 and tree.cost[goal_idx] < best_cost - 1e-12:
                best_cost = float(tree.cost[goal_idx])
                elapsed = deadline.elapsed()
                if first_time is None:
                    first_time = elapsed
                progress_log.append((elapsed, best_cost))
                if progress is not None:
                    progress(elapsed, best_cost)
                if budget.stop_at_first:
                    break
                if p["informed"] and best_cost < last_prune_cost * (1.0 - float(p["prune_threshold"])):
                    last_prune_cost = best_cost
                    old_to_new = tree.compact(~prunable(tree.nodes, tree.costs, goal, best_cost))
                    goal_idx = int(old_to_new[goal_idx])

        result = PlanResult(
            success=False,
            status=Status.TIMEOUT,
            iterations=it,
            tree_sizes=[len(tree)],
            first_solution_time_s=first_time,
            progress=progress_log,
            extra={
                "trees": [(tree.nodes.copy(), tree.parents.copy())],
                "ellipsoid": ellipsoid,
                "rewires": ops.rewires,
                "step_size": step,
            },
        )
        if goal_idx >= 0:
            path = tree.path(goal_idx)
            result.status = Status.EXACT
            result.success = True
            result.path = path
            result.cost = path_length(path)
        return result
