"""How the named queries are built (IK, their computed label) and the search behind the paper's Test B.

:func:`build_named_queries` constructs Tests A and B from their :class:`~towerbench.queries.named.NamedSpec`
(IK, the motion check, A* only: deterministic); the packaged file is read by :mod:`towerbench.queries.named`.

Test B is a crossing of the leg whose shortest route passes a singularity.

Test B (§4.2) has the tool cross a thick angle-steel member from the right side of the tower to the
adjacent left side, and the baselines' paths "fall into singular configurations" where BBI-RRT* Connect's
do not. :func:`search_test_b` looks for such a query instead of asserting one:

1. **Candidates.** A grid of tool orientations (elevation and yaw of the tool axis in the leg-0 mount frame)
   and of mirror-placed endpoint pairs off the outer faces of the L125×10 leg's two flanges (distance along
   the flange, distance out of its face, height): :class:`Candidate`, :data:`DEFAULT_GRID`.
2. **Well-posed endpoints** (:func:`towerbench.queries.screening.endpoint_rejection`: valid, manipulability
   ≥ 0.1 · C_MAX, arm ≥ 8 mm from the tower) and a straight segment blocked by the leg.
3. **The shortest route** (:func:`shortest_route`: A* on a 1 cm grid, deterministic and resolution-optimal,
   then :func:`towerbench.queries.screening.greedy_shortcut`) and its dense manipulability profile along the
   executed motion (:func:`route_profile`: ``problem.path_joints`` at the planning resolution).
4. **Kept** when that route dips below the execution threshold (0.05 · C_MAX) *and* a route at or above it
   exists: A* on :class:`ManipulabilityAwareProblem` (every configuration of every checked motion at or
   above ``AWARE_FLOOR`` · C_MAX) finds a path that ``problem.executability`` accepts.

Where the route dips, the profile names the factor that vanishes. For this arm (spherical wrist,
``a2 = 0.256 m``, ``d4 = 0.21 m``) Yoshikawa's measure factors exactly as
``C(q) = a2 · d4 · ρ · sin(elbow) · |sin θ5|`` (:func:`singular_factors`): ``ρ`` the distance of the wrist
centre from joint 1's axis (shoulder singularity at 0), ``sin(elbow)`` of the angle between upper arm and
forearm (stretched or folded elbow at 0), ``|sin θ5|`` (wrist singularity at 0).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.errors import QueryError
from towerbench.experiment.trial import TrialOutcome, fixed, run_trials
from towerbench.planner import Budget, make_planner
from towerbench.problem import MANIPULABILITY_THRESHOLD, PlanningProblem
from towerbench.problem_api import ProblemAPI
from towerbench.queries.model import Query
from towerbench.queries.named import NAMED_SPACE, NAMED_SPECS, REGION, NamedSpec, flange_point
from towerbench.queries.screening import (
    DEFAULT_ORACLES,
    endpoint_rejection,
    greedy_shortcut,
    label_query,
    metric_path_length,
)
from towerbench.robot.kinematics import fk_frames
from towerbench.types import BoolArray, FloatArray, State
from towerbench.world import World

log = logging.getLogger(__name__)

#: Manipulability floor (fraction of ``C_MAX``) of the manipulability-aware oracle: a margin above the threshold.
AWARE_FLOOR = 0.06
#: A* grid (m) of the shortest route, as the screening's oracle.
ROUTE_RESOLUTION = 0.01
#: A* iteration cap per route search (a capped search is a failed one: the candidate is dropped).
ROUTE_MAX_ITERATIONS = 150_000
#: The thick member Test B crosses: the L125×10 leg below and above its splice, and the splice's cover plates.
LEG_MEMBERS = frozenset({"leg0_0", "leg0_1", "cover_l0_s0_a", "cover_l0_s0_b"})
#: Names of the factors of :func:`singular_factors`, in order.
FACTORS = ("shoulder", "elbow", "wrist")


def tool_rotation(world: World, elevation_deg: float, yaw_deg: float) -> FloatArray:
    """World tool rotation whose ``z`` axis has the given elevation and yaw in the mount frame.

    The tool ``x`` axis is the leg direction (mount ``z``) made perpendicular to the tool axis.
    """
    m = world.mount_pose[:3, :3]
    a, b = math.radians(elevation_deg), math.radians(yaw_deg)
    d = m @ np.array([math.cos(a) * math.cos(b), math.cos(a) * math.sin(b), math.sin(a)])
    x = m[:, 2] - float(np.dot(m[:, 2], d)) * d
    if np.linalg.norm(x) < 1e-6:
        raise QueryError(f"tool axis along the leg (elevation {elevation_deg}°): no tool x axis")
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


def mount_point(world: World, x: float, y: float, dz: float) -> FloatArray:
    """World position of mount-frame ``(x, y)`` at ``dz`` above the arm shoulder's height along the leg."""
    m = world.mount_pose
    h = float(np.dot(np.asarray(world.region.shoulder, float) - m[:3, 3], m[:3, 2]))
    return m[:3, 3] + x * m[:3, 0] + y * m[:3, 1] + (h + dz) * m[:3, 2]


def ik_common(world: World, rot: FloatArray, points: list[FloatArray]) -> tuple[int, list[FloatArray]]:
    """The collision-free IK branch valid at every point whose configurations are closest to ``HOME_Q``.

    Raises:
        QueryError: No branch is valid and collision-free at every point.
    """
    best: tuple[float, int, list[FloatArray]] | None = None
    for branch in range(rb.N_BRANCHES):
        qs = []
        for p in points:
            t = np.eye(4)
            t[:3, :3] = world.base_pose[:3, :3].T @ rot
            t[:3, 3] = world.base_pose[:3, :3].T @ (p - world.base_pose[:3, 3])
            q, ok = rb.ik_branch(t[None], branch)
            if not bool(np.asarray(ok).ravel()[0]) or world.in_collision(np.asarray(q)[0]):
                break
            qs.append(np.asarray(q)[0])
        else:
            score = -sum(float(np.linalg.norm(q - rb.HOME_Q)) for q in qs)
            if best is None or score > best[0]:
                best = (score, branch, qs)
    if best is None:
        raise QueryError("no common collision-free IK branch for the named query")
    return best[1], best[2]


def spec_query(world: World, spec: NamedSpec, query_id: int = 0) -> Query:
    """The query of ``spec`` (no difficulty label; ``straight_line_free`` computed with the motion check)."""
    rot = tool_rotation(world, spec.elevation_deg, spec.yaw_deg)
    a, b = mount_point(world, *spec.start), mount_point(world, *spec.goal)
    branch, (qa, qb) = ik_common(world, rot, [a, b])
    q = Query(query_id, spec.name, rot, branch, a, b, qa, qb)
    problem = PlanningProblem(world, q, NAMED_SPACE)
    free = bool(problem.is_motion_valid(problem.start, problem.goal))
    return Query(query_id, spec.name, rot, branch, a, b, qa, qb, straight_line_free=free)


def named_difficulty(world: World, query: Query) -> dict[str, Any]:
    """The computed difficulty label of a named query (see the module docstring)."""
    problem = PlanningProblem(world, query, NAMED_SPACE)
    label = label_query(problem, DEFAULT_ORACLES[NAMED_SPACE])
    if label is None:
        raise QueryError(f"named query {query.name!r}: no oracle solves it")
    route = shortest_route(problem)
    if route is None:
        raise QueryError(f"named query {query.name!r}: A* finds no route")
    prof = route_profile(problem, route)
    return {
        **label.to_dict(),
        "shortest_route_min_manipulability": round(prof.min_fraction, 4),
        "shortest_route_limiting_factor": prof.limiting_factor,
    }


def build_named_queries(world: World | None = None) -> list[Query]:
    """Construct test_a and test_b in Region 1 (deterministic: IK, the motion check and A* only)."""
    own = world is None
    world = world or World(REGION)
    try:
        out = []
        for k, spec in enumerate(NAMED_SPECS):
            q = spec_query(world, spec, 100 + k)
            out.append(
                Query(
                    q.id,
                    q.name,
                    q.tool_rotation,
                    q.branch,
                    q.start_position,
                    q.goal_position,
                    q.start_joints,
                    q.goal_joints,
                    q.straight_line_free,
                    named_difficulty(world, q),
                )
            )
        return out
    finally:
        if own:
            world.close()


@dataclass(frozen=True)
class Candidate:
    """One Test B candidate: tool orientation and a mirror pair of endpoints off the leg's flanges.

    Attributes:
        elevation_deg: Tool axis elevation (mount frame, towards ``+z``).
        yaw_deg: Tool axis yaw (about mount ``z``, from ``+x`` towards ``+y``).
        dz: Height of both endpoints above the shoulder (m).
        along: Distance of each endpoint along its flange from the heel (m).
        off: Distance of each endpoint out of its flange's outer face (m).
    """

    elevation_deg: float
    yaw_deg: float
    dz: float
    along: float
    off: float

    def spec(self, name: str = "test_b") -> NamedSpec:
        """The :class:`~towerbench.queries.named.NamedSpec` (start off flange A, goal off flange B)."""
        return NamedSpec(
            name,
            self.elevation_deg,
            self.yaw_deg,
            (*flange_point(1, self.along, self.off), self.dz),
            (*flange_point(-1, self.along, self.off), self.dz),
        )


#: The searched grid: ``(elevations, yaws, heights, (along, off) pairs)``.
DEFAULT_GRID: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[tuple[float, float], ...]] = (
    tuple(float(a) for a in range(-60, 61, 10)),
    (-20.0, 0.0, 20.0),
    (0.0, 0.1, 0.2, 0.3, 0.4),
    ((0.078, 0.078), (0.12, 0.05), (0.05, 0.12)),
)


def grid_candidates(grid: tuple[Any, Any, Any, Any] = DEFAULT_GRID) -> list[Candidate]:
    """All candidates of ``grid``, in a fixed order."""
    elevations, yaws, heights, placements = grid
    return [
        Candidate(float(a), float(b), float(dz), float(u), float(v))
        for a, b, dz, (u, v) in itertools.product(elevations, yaws, heights, placements)
    ]


def singular_factors(q: FloatArray) -> FloatArray:
    """``(ρ, sin(elbow), |sin θ5|)`` per row of ``q``: ``C(q) = a2 · d4 · ρ · sin(elbow) · |sin θ5|`` exactly.

    ``ρ`` (m) is the distance of the wrist centre from joint 1's axis, ``sin(elbow)`` the sine of the angle
    between the upper arm (shoulder → elbow) and the forearm (elbow → wrist centre).
    """
    q = np.atleast_2d(np.asarray(q, float))
    f = fk_frames(q)
    shoulder, elbow, wrist = f[:, 1, :3, 3], f[:, 3, :3, 3], f[:, 4, :3, 3]
    rho = np.hypot(wrist[:, 0], wrist[:, 1])
    u, v = elbow - shoulder, wrist - elbow
    s_elbow = np.linalg.norm(np.cross(u, v), axis=1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
    return np.column_stack([rho, s_elbow, np.abs(np.sin(q[:, 4]))])


def limiting_factor(q: FloatArray) -> str:
    """Which factor of :func:`singular_factors` is furthest below its own maximum at ``q``."""
    rho, s_elbow, s_wrist = singular_factors(q)[0]
    rho_max = float(rb.C_MAX / (rb.MDH_A[2] * rb.MDH_D[3]))  # ρ at C_MAX with both sines 1
    return FACTORS[int(np.argmin([rho / rho_max, s_elbow, s_wrist]))]


class ManipulabilityAwareProblem:
    """A task problem whose states and motions are valid only at manipulability ≥ ``floor`` · C_MAX.

    A proxy: every other attribute is the wrapped problem's. A state needs the floor at its IK
    configuration; a motion needs it at every configuration the motion check validates
    (``edge_joints`` at the resolution). Used only as an oracle that a route above the threshold exists.

    Args:
        problem: The wrapped problem.
        floor: Manipulability floor as a fraction of ``C_MAX``.
    """

    def __init__(self, problem: PlanningProblem, floor: float = AWARE_FLOOR) -> None:
        self._p = problem
        self._limit = float(floor) * float(rb.C_MAX)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._p, name)

    def is_valid(self, x: State) -> bool:
        return bool(self.is_valid_batch(np.asarray(x, float)[None])[0])

    def is_valid_batch(self, xs: FloatArray) -> BoolArray:
        ok = self._p.is_valid_batch(xs)
        idx = np.flatnonzero(ok)
        if len(idx):
            ok[idx] = self._p.manipulability_batch(self._p.to_joints_batch(np.atleast_2d(xs)[idx])) >= self._limit
        return ok

    def is_motion_valid(self, a: State, b: State) -> bool:
        if not self._p.is_motion_valid(a, b):
            return False
        qs = self._p.edge_joints(a, b)
        return qs is not None and bool(np.all(self._p.manipulability_batch(qs) >= self._limit))

    def is_motion_valid_batch(self, a: FloatArray, b: FloatArray) -> BoolArray:
        return np.array([self.is_motion_valid(x, y) for x, y in zip(np.atleast_2d(a), np.atleast_2d(b), strict=True)])


def shortest_route(
    problem: Any, max_iterations: int = ROUTE_MAX_ITERATIONS, time_limit: float = 60.0
) -> FloatArray | None:
    """A* at :data:`ROUTE_RESOLUTION` then :func:`~towerbench.queries.screening.greedy_shortcut`, or None.

    The shortcut uses the same problem's motion check.

    One trial of :func:`~towerbench.experiment.trial.run_trials` (base seed 0, the problem's region and query id,
    run 0); A* draws no random numbers, so the route does not depend on the seed.
    """
    (trial,) = run_trials(
        {"a_star": lambda: make_planner("a_star", resolution=ROUTE_RESOLUTION)},
        {int(problem.query.id): fixed(problem)},
        1,
        budget=Budget(time_limit=time_limit, max_iterations=max_iterations, stop_at_first=True),
        seed=0,
        region=int(problem.world.region.id),
    )
    res = trial.outcome.result
    if not trial.outcome.success or res is None or res.path is None:
        return None
    return greedy_shortcut(problem, np.asarray(res.path, float))


@dataclass(frozen=True)
class RouteProfile:
    """The dense manipulability profile of a route.

    Attributes:
        length: Planning-space length (m in task space).
        min_fraction: Smallest ``C(q) / C_MAX`` over the dense motion.
        argmin_joints: The configuration where it is smallest (rad).
        factors: :func:`singular_factors` there.
        limiting_factor: The factor that vanishes there (:data:`FACTORS`).
        executable: ``problem.executability`` accepts the route.
    """

    length: float
    min_fraction: float
    argmin_joints: FloatArray
    factors: FloatArray
    limiting_factor: str
    executable: bool


def route_profile(problem: PlanningProblem, path: FloatArray) -> RouteProfile:
    """:class:`RouteProfile` of a planning-space path of ``problem``."""
    dense = problem.path_joints(path)
    m = problem.manipulability_batch(dense) / rb.C_MAX
    i = int(np.argmin(m))
    verdict = problem.executability(path, threshold=MANIPULABILITY_THRESHOLD)
    return RouteProfile(
        metric_path_length(problem, np.asarray(path, float)),
        float(m[i]),
        dense[i].copy(),
        singular_factors(dense[i])[0],
        limiting_factor(dense[i]),
        bool(verdict.executable),
    )


@dataclass(frozen=True)
class CandidateResult:
    """What the search measured for one candidate that passed the endpoint and straight-line filters.

    Attributes:
        candidate: The candidate.
        query: Its query.
        shortest: Profile of the shortest route (None: A* found none within its cap).
        aware: Profile of the manipulability-aware route (None: not searched or none found).
        straight_distance: Start–goal distance (m).
    """

    candidate: Candidate
    query: Query
    shortest: RouteProfile | None
    aware: RouteProfile | None
    straight_distance: float

    @property
    def kept(self) -> bool:
        """The shortest route dips below the threshold and an executable route exists."""
        return (
            self.shortest is not None
            and self.shortest.min_fraction < MANIPULABILITY_THRESHOLD
            and self.aware is not None
            and self.aware.executable
        )

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers."""
        out: dict[str, Any] = {**vars(self.candidate), "branch": self.query.branch, "kept": self.kept}
        for name, prof in (("shortest", self.shortest), ("aware", self.aware)):
            if prof is not None:
                out[f"{name}_min"] = round(prof.min_fraction, 4)
                out[f"{name}_detour"] = round(prof.length / self.straight_distance, 4)
                out[f"{name}_factor"] = prof.limiting_factor
        return out


def blocking_members(problem: PlanningProblem, step: float = 0.005) -> set[str]:
    """Tower members the arm runs into along the straight start–goal tool segment (exact checker).

    The segment is sampled every ``step`` metres and each sample's IK on the query's branch checked on its
    own (a segment whose IK is not continuous is still sampled).
    """
    a, b = np.asarray(problem.start, float), np.asarray(problem.goal, float)
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / step) + 1)
    qs = problem.to_joints_batch(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    qs = qs[~np.isnan(qs).any(axis=1)]
    world = problem.world
    hit = np.flatnonzero(world.in_collision_batch(qs)) if len(qs) else []
    return {member for i in hit for _, member, _ in world.contacts(qs[i])}


def evaluate_candidate(world: World, cand: Candidate) -> CandidateResult | None:
    """Steps 2–4 of the module docstring for one candidate; None when its endpoints or straight line fail."""
    try:
        query = spec_query(world, cand.spec())
    except QueryError:
        return None
    problem = PlanningProblem(world, query, NAMED_SPACE)
    if endpoint_rejection(problem) is not None or query.straight_line_free:
        return None
    if not blocking_members(problem) & LEG_MEMBERS:
        return None
    dist = float(np.linalg.norm(problem.goal - problem.start))
    route = shortest_route(problem)
    shortest = None if route is None else route_profile(problem, route)
    aware = None
    if shortest is not None and shortest.min_fraction < MANIPULABILITY_THRESHOLD:
        aware_route = shortest_route(ManipulabilityAwareProblem(problem))
        aware = None if aware_route is None else route_profile(problem, aware_route)
    return CandidateResult(cand, query, shortest, aware, dist)


def search_test_b(
    world: World, candidates: Iterable[Candidate] | None = None, deadline_s: float = math.inf
) -> list[CandidateResult]:
    """Evaluate ``candidates`` (default :data:`DEFAULT_GRID`) in order until the deadline.

    Returns:
        The results of every candidate with well-posed endpoints and a blocked straight line, kept ones
        first, then by the shortest route's minimum manipulability (lowest first).
    """
    t0 = time.monotonic()
    out = []
    for cand in grid_candidates() if candidates is None else candidates:
        if time.monotonic() - t0 > deadline_s:
            log.warning("test-b search: deadline after %d results", len(out))
            break
        res = evaluate_candidate(world, cand)
        if res is not None:
            log.info("test-b candidate %s", res.summary())
            out.append(res)
    return sorted(out, key=lambda r: (not r.kept, r.shortest.min_fraction if r.shortest else math.inf))


#: The baselines Test B must separate on (the paper's compared methods and their stand-ins, and A*).
BASELINES = ("rrt_star_connect", "bas_rrt_star_connect", "ompl_rrt_connect", "ompl_prm_star", "ompl_bit_star", "a_star")


def _path_minimum(problem: ProblemAPI, outcome: TrialOutcome) -> float | None:
    """Min ``C/C_MAX`` over the dense path of a successful trial (in the trial's process), else None."""
    res = outcome.result
    if not outcome.success or res is None or res.path is None:
        return None
    verdict = problem.executability(np.asarray(res.path, float), check_collision=False)  # type: ignore[attr-defined]
    return float(verdict.min_manipulability / rb.C_MAX)


def path_minima(
    world: World,
    query: Query,
    planners: Iterable[str],
    runs: Iterable[int],
    time_limit: float = 2.0,
    space: str = NAMED_SPACE,
    seed: int = 0,
    query_index: int | None = None,
) -> dict[str, list[float | None]]:
    """``planner → [min C/C_MAX over the dense path, per run]`` (None where planning failed or crashed).

    Each planner runs at its default stop rule within ``time_limit`` (as the leaderboard's named runs), one
    :func:`~towerbench.experiment.trial.run_trials` trial per run: its stream is
    ``trial_seed(seed, region, query_index, run)``.

    Args:
        world: The world.
        query: The query.
        planners: Registered planner names.
        runs: Run numbers (they enter the trial seeds).
        time_limit: Seconds per trial.
        space: Planning space.
        seed: Base seed.
        query_index: The query number in the trial seeds (default ``query.id``); the leaderboard's named sweep
            numbers the named queries by their place in the named file.
    """
    names = list(planners)
    key = int(query.id if query_index is None else query_index)
    problem = PlanningProblem(world, query, space)  # no per-trial state: one problem serves every trial
    out: dict[str, list[float | None]] = {name: [] for name in names}
    trials = run_trials(
        {name: lambda name=name: make_planner(name) for name in names},
        {key: fixed(problem)},
        list(runs),
        budget=Budget(time_limit=time_limit),
        seed=seed,
        region=int(world.region.id),
        collect=_path_minimum,
    )
    for trial in trials:  # run → planner order; each planner's list stays in run order
        out[trial.key.planner].append(trial.collected)
    return out


def separates(minima: dict[str, list[float | None]], baselines: Iterable[str] = BASELINES) -> list[bool]:
    """Per run: whether at least one baseline's path dips below the execution threshold."""
    rows = [minima[b] for b in baselines if b in minima]
    return [any(v is not None and v < MANIPULABILITY_THRESHOLD for v in col) for col in zip(*rows, strict=True)]
