"""Generator of the frozen query sets (maintainers only; the benchmark loads the frozen files).

A query is kept when: start and goal are collision-free tool-tip positions near the tower (the tool
within ``near`` of a member, like an operation target such as a bolt), both have IK on one common
branch within the joint limits, and a reference planner connects them in task space within a budget.
Most kept queries (``blocked_fraction``) have a straight start–goal segment in collision, so they need
planning. Deterministic given ``seed``.
"""

from __future__ import annotations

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


def _rot_from_z(z: FloatArray, roll: float) -> FloatArray:
    """A rotation whose third column is ``z`` (unit), rolled by ``roll`` about it."""
    z = z / np.linalg.norm(z)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    return np.column_stack([c * x + s * y, -s * x + c * y, z])


def _random_tool_rotation(rng: np.random.Generator, base_rot: FloatArray) -> FloatArray:
    # approach direction: toward the tower interior (base +x) within ±60° yaw and ±35° pitch
    yaw = rng.uniform(-math.pi / 3, math.pi / 3)
    pitch = rng.uniform(-0.6, 0.6)
    z_local = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    return base_rot @ _rot_from_z(z_local, rng.uniform(-math.pi, math.pi))


def _sample_position(rng: np.random.Generator, world: World) -> FloatArray:
    # a point in the front half-shell around the shoulder, in the base frame, then to the world
    r = rng.uniform(0.28, 0.62)
    az = rng.uniform(-0.75 * math.pi, 0.75 * math.pi)
    el = rng.uniform(-0.9, 0.9)
    p_local = np.array([0.0, 0.0, rb.MDH_D[0]]) + r * np.array(
        [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
    )
    return world.base_pose[:3, :3] @ p_local + world.base_pose[:3, 3]


def generate_queries(
    region: int,
    n: int = 24,
    seed: int = 0,
    blocked_fraction: float = 0.75,
    near: float = 0.15,
    planner: str = "ompl_rrt_connect",
    budget_s: float = 5.0,
    max_attempts: int = 20000,
) -> list[Query]:
    """Generate ``n`` valid, solvable queries for ``region`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    n_blocked = math.ceil(blocked_fraction * n)
    kept: list[Query] = []
    blocked = 0
    with World(region) as world:
        base_rot = world.base_pose[:3, :3]
        tool_link = len(rb.ARM_LINKS) - 1
        for _ in range(max_attempts):
            if len(kept) == n:
                break
            rot = _random_tool_rotation(rng, base_rot)
            branches = rng.permutation(8)
            pts = [_sample_position(rng, world) for _ in range(2)]
            for branch in branches:
                q = Query(len(kept), "", rot, int(branch), pts[0], pts[1], np.full(6, np.nan), np.full(6, np.nan))
                prob = PlanningProblem(world, q, "task")
                joints = [prob.to_joints(p) for p in pts]
                if any(j is None for j in joints):
                    continue
                if not all(prob.is_valid(p) for p in pts):
                    break
                if any(world.link_clearances(j)[tool_link] > near for j in joints):
                    break
                if float(np.linalg.norm(pts[1] - pts[0])) < 0.15:
                    break
                free = prob.is_motion_valid(pts[0], pts[1])
                if not free and blocked >= n_blocked:
                    break
                if free and len(kept) - blocked >= n - n_blocked:
                    break
                res = make_planner(planner).solve(prob, Budget(time_limit=budget_s, stop_at_first=True), rng)
                if not res.success:
                    break
                blocked += not free
                kept.append(
                    Query(len(kept), f"r{region}-q{len(kept):02d}", rot, int(branch), pts[0], pts[1],
                          joints[0], joints[1], straight_line_free=bool(free))
                )
                log.info("region %d: query %d kept (branch %d, straight line %s)", region, len(kept) - 1,
                         branch, "free" if free else "blocked")
                break
    if len(kept) < n:
        log.warning("region %d: only %d of %d queries found", region, len(kept), n)
    return kept


def generate_and_save(region: int, n: int = 24, seed: int = 0, directory: Path | None = None) -> Path:
    """Generate and write the frozen query set of ``region`` (and update the hash index)."""
    return save_queries(region, generate_queries(region, n=n, seed=seed), directory)
