"""Generator of the frozen query sets (maintainers only; the benchmark loads the frozen files).

A query is kept when: start and goal are collision-free tool-tip positions near the tower (the tool
within ``near`` of a member, like an operation target such as a bolt) for both collision checkers,
both have IK on one common branch within the joint limits, and a reference planner (a baseline, not
the proposed method) connects them in task space within a budget.
Most kept queries (``blocked_fraction``) have a straight start–goal segment in collision, so they need
planning. Deterministic given ``seed``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np

from towerbench import robot as rb
from towerbench.planner import Budget, make_planner
from towerbench.problem import PlanningProblem
from towerbench.queries import Query, save_queries
from towerbench.types import FloatArray
from towerbench.world import World

log = logging.getLogger(__name__)


def _candidate(rng: np.random.Generator, world: World) -> tuple[FloatArray, int, FloatArray, FloatArray]:
    """A candidate (tool rotation, branch, start, goal): the start from a random arm configuration, so
    IK exists there; the goal 0.15–0.45 m away with the same tool orientation."""
    q = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER)
    t = world.base_pose @ rb.fk(q)
    d = rng.normal(size=3)
    goal = t[:3, 3] + d / np.linalg.norm(d) * rng.uniform(0.15, 0.45)
    return t[:3, :3].copy(), int(rb.branch_of(q)), t[:3, 3].copy(), goal


def generate_queries(
    region: int,
    n: int = 24,
    seed: int = 0,
    blocked_fraction: float = 0.75,
    near: float = 0.15,
    planners: tuple[str, ...] = ("rrt_star_connect", "ompl_rrt_connect"),
    budget_s: float = 5.0,
    max_attempts: int = 500000,
) -> list[Query]:
    """Generate ``n`` valid, solvable queries for ``region`` (see the module docstring).

    A candidate is solvable when one of the reference ``planners`` (baselines, not the proposed
    method) connects it in task space within ``budget_s`` seconds.
    """
    rng = np.random.default_rng(seed)
    n_blocked = math.ceil(blocked_fraction * n)
    kept: list[Query] = []
    blocked = 0
    tool_link = len(rb.ARM_LINKS) - 1
    with World(region) as world:
        for _ in range(max_attempts):
            if len(kept) == n:
                break
            rot, branch, start, goal = _candidate(rng, world)
            q = Query(len(kept), "", rot, branch, start, goal, np.full(6, np.nan), np.full(6, np.nan))
            prob = PlanningProblem(world, q, "task")
            exact = PlanningProblem(world, q, "task", collision="exact")
            joints = [prob.to_joints(p) for p in (start, goal)]
            if any(j is None for j in joints):
                continue
            # valid for both checkers: every planner, whatever its backend, can start
            if not all(prob.is_valid(p) and exact.is_valid(p) for p in (start, goal)):
                continue
            if any(world.link_clearances(j)[tool_link] > near for j in joints):
                continue
            free = prob.is_motion_valid(start, goal)
            if (not free and blocked >= n_blocked) or (free and len(kept) - blocked >= n - n_blocked):
                continue
            solved = any(
                make_planner(name).solve(prob, Budget(time_limit=budget_s, stop_at_first=True), rng).success
                for name in planners
            )
            if not solved:
                continue
            blocked += not free
            name = f"r{region}-q{len(kept):02d}"
            kept.append(Query(len(kept), name, rot, branch, start, goal, joints[0], joints[1], bool(free)))
            log.info("region %d: %s kept (branch %d, straight line %s)", region, name, branch,
                     "free" if free else "blocked")
    if len(kept) < n:
        log.warning("region %d: only %d of %d queries found", region, len(kept), n)
    return shuffle_queries(kept, region)


def shuffle_queries(queries: list[Query], region: int) -> list[Query]:
    """A fixed permutation (seeded by the region), renumbered: blocked and free queries interleave,
    so any prefix of the set (e.g. ``queries=[0..9]``) has about the set's share of blocked ones."""
    order = np.random.default_rng(1000 + region).permutation(len(queries))
    return [
        dataclasses.replace(queries[k], id=i, name=f"r{region}-q{i:02d}") for i, k in enumerate(order)
    ]


def generate_and_save(region: int, n: int = 24, seed: int = 0, directory: Path | None = None) -> Path:
    """Generate and write the frozen query set of ``region`` (and update the hash index)."""
    return save_queries(region, generate_queries(region, n=n, seed=seed), directory)
