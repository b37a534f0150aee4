"""Screening of query sets: trustworthy endpoints, planner-independent feasibility, difficulty labels, splits.

A candidate query enters a set only if

1. **its endpoints are well-posed:** both are valid for both collision checkers, their manipulability is at
   least :data:`ENDPOINT_MANIPULABILITY_FLOOR` · C_MAX (twice the execution threshold, so no planner starts or
   ends singular whatever it does), and the arm is at least :data:`ENDPOINT_MIN_CLEARANCE` from the tower;
2. **an oracle solves it:** feasibility is decided by :data:`DEFAULT_ORACLES`, planners run with settings no
   ranked configuration uses (A* at a 1 cm grid with a large iteration cap, which is deterministic and
   resolution-complete; PRM*/BIT* with a generous budget), never by the proposed method, its RRT*-Connect
   core or OMPL RRTConnect (:data:`NOT_ORACLES`, refused). A query no oracle solves is dropped and counted.

Each kept query carries a :class:`Difficulty` label in its file: ``straight_line_free`` (computed with the
motion check), ``detour_ratio`` (the oracle path's length after :func:`greedy_shortcut` over the straight
start–goal distance, both in the planning-space metric; 1 when the straight line is free) and
``narrow_passage`` (no oracle solves the query when the tower is inflated by :data:`NARROW_INFLATION`: every
route passes closer than that to the steel).

The kept queries of a region are dealt into the disjoint ``tuning`` and ``test`` splits
(:data:`~towerbench.queries.model.QUERY_SET_SPLITS`; :func:`assign_splits`, checked by :func:`assert_disjoint`):
defaults are chosen on ``tuning`` only and the leaderboard reports ``test``.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.errors import ConfigError
from towerbench.experiment.trial import fixed, run_trials
from towerbench.planner import Budget, Status, make_planner
from towerbench.problem import PlanningProblem
from towerbench.queries.model import QUERY_SET_SPLITS, Query, query_hash
from towerbench.types import FloatArray
from towerbench.world import World

log = logging.getLogger(__name__)

#: Endpoint manipulability floor, as a fraction of ``C_MAX`` (the execution threshold is 0.05).
ENDPOINT_MANIPULABILITY_FLOOR = 0.1
#: Smallest arm–tower distance (m) at an endpoint: 3 mm beyond the default 5 mm collision margin.
ENDPOINT_MIN_CLEARANCE = 0.008
#: Tower inflation (m, added to the collision margin) under which an oracle failure marks a narrow passage.
NARROW_INFLATION = 0.01


#: Planners that may never decide feasibility: the proposed method, its core and the ranked OMPL baseline.
NOT_ORACLES = frozenset({"bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "ompl_rrt_connect", "learned"})


@dataclass(frozen=True)
class OracleSpec:
    """One oracle planner run: a registered planner, its parameters and a generous budget.

    Attributes:
        planner: Registered planner name (not one of :data:`NOT_ORACLES`).
        params: Its parameters.
        time_limit: Seconds per call.
        max_iterations: Iteration cap (a deterministic budget where the planner honours it).
    """

    planner: str
    params: Mapping[str, Any] = field(default_factory=dict)
    time_limit: float = 20.0
    max_iterations: int | None = None

    def __post_init__(self) -> None:
        if self.planner in NOT_ORACLES:
            raise ConfigError(f"planner {self.planner!r} is ranked by the benchmark and cannot be an oracle")


#: The oracles per space, tried in order until one solves (A* is deterministic: it decides most task queries).
DEFAULT_ORACLES: dict[str, tuple[OracleSpec, ...]] = {
    "task": (
        OracleSpec("a_star", {"resolution": 0.01}, time_limit=60.0, max_iterations=2_000_000),
        OracleSpec("ompl_prm_star", {}, time_limit=20.0),
    ),
    "joint": (
        OracleSpec("ompl_prm_star", {}, time_limit=30.0),
        OracleSpec("ompl_bit_star", {}, time_limit=30.0),
    ),
    # 5-D (A* is task-only): the joint space's sampling-based oracles and budgets
    "task_free": (
        OracleSpec("ompl_prm_star", {}, time_limit=30.0),
        OracleSpec("ompl_bit_star", {}, time_limit=30.0),
    ),
}


@dataclass(frozen=True)
class Difficulty:
    """The difficulty label of a query (stored in its file under ``difficulty``).

    Attributes:
        straight_line_free: The straight start–goal motion is valid (computed, never written by hand).
        detour_ratio: Oracle path length (:func:`greedy_shortcut`) over the straight distance, planning-space
            units; 1 when the straight line is free.
        narrow_passage: No oracle solves the query with the tower inflated by :data:`NARROW_INFLATION`.
        oracle: The oracle planner that solved it.
        space: The space the label was computed in.
    """

    straight_line_free: bool
    detour_ratio: float
    narrow_passage: bool
    oracle: str
    space: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "straight_line_free": bool(self.straight_line_free),
            "detour_ratio": round(float(self.detour_ratio), 4),
            "narrow_passage": bool(self.narrow_passage),
            "oracle": self.oracle,
            "space": self.space,
        }


@dataclass
class ScreeningCounts:
    """Why candidates were dropped (reported by the generator, stored in the query file)."""

    candidates: int = 0
    invalid_endpoint: int = 0
    singular_endpoint: int = 0
    near_tower: int = 0
    unsolved: int = 0
    kept: int = 0

    def to_dict(self) -> dict[str, int]:
        """JSON-ready dict."""
        return dict(vars(self))


def endpoint_rejection(
    problem: PlanningProblem,
    exact: PlanningProblem | None = None,
    floor: float = ENDPOINT_MANIPULABILITY_FLOOR,
    min_clearance: float = ENDPOINT_MIN_CLEARANCE,
) -> str | None:
    """Why the query's endpoints are not acceptable, or None.

    Args:
        problem: The query's problem (planning checker).
        exact: The same query with the exact checker (both must accept the endpoints); None: skip.
        floor: Manipulability floor (fraction of ``C_MAX``).
        min_clearance: Smallest arm–tower distance (m).

    Returns:
        ``"invalid_endpoint"``, ``"singular_endpoint"``, ``"near_tower"`` or None.
    """
    for x in (problem.start, problem.goal):
        if not problem.is_valid(x) or (exact is not None and not exact.is_valid(x)):
            return "invalid_endpoint"
    joints = [problem.to_joints(x) for x in (problem.start, problem.goal)]
    if any(q is None for q in joints):
        return "invalid_endpoint"
    if min(problem.manipulability(q) for q in joints) < floor * rb.C_MAX:
        return "singular_endpoint"
    if min(problem.world.clearance(q) for q in joints) < min_clearance:
        return "near_tower"
    return None


def greedy_shortcut(problem: PlanningProblem, path: FloatArray) -> FloatArray:
    """Greedy deterministic shortcut: from each kept waypoint jump to the farthest one with a valid motion.

    Not the planners' random, opt-in smoothing (:func:`towerbench.planners.common.paths.shortcut`): the oracle
    path is shortened the same way on every run, so its length is a reproducible label.
    """
    path = np.atleast_2d(np.asarray(path, float))
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not problem.is_motion_valid(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return np.asarray(out)


def metric_path_length(problem: PlanningProblem, path: FloatArray) -> float:
    """Length of a waypoint path in ``problem``'s own planning-space metric (``problem.distance``).

    The planners' :func:`towerbench.planners.common.paths.path_length` sums Euclidean steps of a bare array;
    this one asks the problem, so it measures whatever metric the problem defines.
    """
    return float(sum(problem.distance(a, b) for a, b in zip(path[:-1], path[1:], strict=True)))


def oracle_solve(
    problem: PlanningProblem, oracles: Sequence[OracleSpec], seed: int = 0
) -> tuple[str, FloatArray] | None:
    """The first oracle's exact path for ``problem`` (:func:`greedy_shortcut`), or None if none solves it.

    Each oracle call is one trial of :func:`~towerbench.experiment.trial.run_trials` (query ``problem.query.id``,
    run 0): its stream is ``trial_seed(seed, region, query, 0)``, which matters only to the randomised oracles
    (OMPL's PRM*/BIT*, each in a fresh process); A* is deterministic.

    Args:
        problem: The problem (its own checker; paths pass the planner's dense exact re-check).
        oracles: Tried in order.
        seed: Base seed of the oracles' trial seeds.

    Raises:
        RuntimeError: An oracle crashed (a query must not be dropped as unsolved because of a bug).
    """
    for spec in oracles:
        if problem.space not in make_planner(spec.planner).spaces:
            continue
        budget = Budget(time_limit=spec.time_limit, max_iterations=spec.max_iterations, stop_at_first=True)
        (trial,) = run_trials(
            {spec.planner: lambda spec=spec: make_planner(spec.planner, **dict(spec.params))},
            {int(problem.query.id): fixed(problem)},
            1,
            budget=budget,
            seed=seed,
            region=int(problem.world.region.id),
        )
        out = trial.outcome
        if out.status == Status.CRASH.value:
            raise RuntimeError(f"oracle {spec.planner} crashed on query {problem.query.name!r}: {out.error}")
        if out.success and out.result is not None and out.result.path is not None:
            return spec.planner, greedy_shortcut(problem, np.asarray(out.result.path, float))
        log.debug("oracle %s: %s on %s", spec.planner, out.status, problem.query.name)
    return None


def label_query(
    problem: PlanningProblem,
    oracles: Sequence[OracleSpec],
    inflated: PlanningProblem | None = None,
    seed: int = 0,
) -> Difficulty | None:
    """The difficulty label of a query, or None when no oracle solves it (the query is dropped).

    Args:
        problem: The query's problem.
        oracles: Oracles, tried in order.
        inflated: The same query over the tower inflated by :data:`NARROW_INFLATION` (None: not labelled
            narrow).
        seed: Oracle seed.
    """
    free = bool(problem.is_motion_valid(problem.start, problem.goal))
    straight = problem.distance(problem.start, problem.goal)
    if free:
        name, ratio = "straight_line", 1.0
    else:
        solved = oracle_solve(problem, oracles, seed)
        if solved is None:
            return None
        name, path = solved
        ratio = metric_path_length(problem, path) / straight if straight > 0 else 1.0
    narrow = False
    if inflated is not None and not free:
        narrow = not _endpoints_valid(inflated) or oracle_solve(inflated, oracles, seed) is None
    return Difficulty(free, max(1.0, ratio), narrow, name, problem.space)


def _endpoints_valid(problem: PlanningProblem) -> bool:
    return bool(problem.is_valid(problem.start) and problem.is_valid(problem.goal))


def assign_splits(
    queries: Sequence[Query], region: int, splits: Sequence[str] = QUERY_SET_SPLITS
) -> dict[str, list[Query]]:
    """Deal queries into disjoint splits by a fixed permutation (seeded by the region), alternately.

    Returns:
        ``{split: queries}``; the queries keep their content (ids and names are given by the caller).
    """
    order = np.random.default_rng(2000 + int(region)).permutation(len(queries))
    out: dict[str, list[Query]] = {s: [] for s in splits}
    for k, idx in enumerate(order):
        out[splits[k % len(splits)]].append(queries[int(idx)])
    assert_disjoint(out)
    return out


def _pair_key(q: Query) -> tuple[float, ...]:
    return tuple(np.round(np.r_[q.start_position, q.goal_position], 6).tolist())


def assert_disjoint(splits: Mapping[str, Iterable[Query]]) -> None:
    """Raise :class:`ConfigError` if a query (by content hash or by start/goal positions) is in two splits."""
    seen: dict[Any, str] = {}
    for name, qs in splits.items():
        for q in qs:
            for key in (query_hash(_unnamed(q)), _pair_key(q)):
                if key in seen and seen[key] != name:
                    raise ConfigError(f"query {q.name!r} is in both splits {seen[key]!r} and {name!r}")
                seen[key] = name


def _unnamed(q: Query) -> Query:
    """The query without id and name (a renamed copy is still the same query)."""
    return dataclasses.replace(q, id=0, name="")


def screen_candidates(
    world: World,
    candidates: Iterable[Query],
    n: int,
    space: str = "task",
    oracles: Sequence[OracleSpec] | None = None,
    inflated_world: World | None = None,
    seed: int = 0,
    blocked_fraction: float = 0.75,
) -> tuple[list[tuple[Query, Difficulty]], ScreeningCounts]:
    """Screen candidates until ``n`` are kept (about ``blocked_fraction`` of them with a blocked straight line).

    Args:
        world: The world (collision margin of the benchmark).
        candidates: Candidate queries (start/goal positions, tool rotation, branch; joints may be NaN).
        n: How many to keep.
        space: The planning space (labels and oracles are computed there).
        oracles: Oracles (default :data:`DEFAULT_ORACLES` of ``space``).
        inflated_world: The same tower with the margin increased by :data:`NARROW_INFLATION` (narrow label).
        seed: Oracle seed.
        blocked_fraction: Share of kept queries whose straight line is blocked.

    Returns:
        The kept ``(query, label)`` pairs (joints filled in) and the counts of dropped candidates.
    """
    oracles = tuple(DEFAULT_ORACLES[space] if oracles is None else oracles)
    n_blocked = int(np.ceil(blocked_fraction * n))
    kept: list[tuple[Query, Difficulty]] = []
    counts = ScreeningCounts()
    for cand in candidates:
        if len(kept) >= n:
            break
        counts.candidates += 1
        try:
            prob = PlanningProblem(world, cand, space)
            exact = PlanningProblem(world, cand, space, collision="exact")
        except Exception:  # no IK on the query's branch: not a candidate
            counts.invalid_endpoint += 1
            continue
        reason = endpoint_rejection(prob, exact)
        if reason is not None:
            setattr(counts, reason, getattr(counts, reason) + 1)
            continue
        free = prob.is_motion_valid(prob.start, prob.goal)
        blocked = sum(not d.straight_line_free for _, d in kept)
        if (not free and blocked >= n_blocked) or (free and len(kept) - blocked >= n - n_blocked):
            continue  # the mix is full for this kind
        inflated = PlanningProblem(inflated_world, cand, space) if inflated_world is not None else None
        label = label_query(prob, oracles, inflated, seed)
        if label is None:
            counts.unsolved += 1
            log.info("candidate dropped: no oracle solves it")
            continue
        joints = [prob.to_joints(prob.start), prob.to_joints(prob.goal)]
        kept.append(
            (
                dataclasses.replace(
                    cand, start_joints=joints[0], goal_joints=joints[1], straight_line_free=label.straight_line_free
                ),
                label,
            )
        )
    counts.kept = len(kept)
    return kept, counts
