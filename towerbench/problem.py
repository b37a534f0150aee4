"""The planning problem over the tower world (implements :class:`towerbench.problem_api.ProblemAPI`).

Three spaces:

* ``task`` — the paper's formulation: a state is the tool-tip position (world frame, 3-D) with the
  query's fixed tool orientation; it maps to joints by analytic IK on the query's fixed branch, so
  every planner sees the same problem. A state is valid when IK succeeds inside the joint limits and
  the configuration is collision-free.
* ``joint`` — the 6-D configuration space inside the joint limits (the OMPL standard).
* ``task_free`` — ``task`` plus a tilt ``ω = (a, b)`` of the tool axis about the tool tip within a 20° cone:
  a state is ``(x, y, z, L a, L b)`` (:mod:`towerbench.robot.task_free_compiled`: the lever ``L``, the cone,
  the unwrapping of joints 4 and 6 along edges); start and goal have tilt 0.

Motion validity never steps over a thin member: consecutive checked configurations are chosen so that
no point of the arm moves more than ``max_sweep`` (default 2.5 mm, half the thinnest 5 mm flange).
In joint space the bound is the global ``Σ_i r_i |Δq_i|`` (``r_i`` bounds the distance of any arm point
from joint axis ``i``); in task space the straight end-effector segment is sampled and refined until the
tighter configuration-dependent bound of :mod:`towerbench.robot.sweep` holds for every step; if IK jumps
(a branch discontinuity near a singularity) the motion is invalid. ``task_free`` edges move the tool tip on
the straight segment and the tilt linearly, refined by the same bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerbench import robot as rb
from towerbench.collision.order import bisection_order
from towerbench.errors import ConfigError, InvalidStateError, QueryError
from towerbench.problem_api import SPACES
from towerbench.queries.model import Query, get_query
from towerbench.robot.fk_compiled import manipulability_compiled
from towerbench.robot.ik_compiled import (
    TaskEdge,
    ik_branch_compiled,
    subdivide,
)
from towerbench.robot.sweep import MAX_LINK_RADIUS, edge_sweeps, joint_sweep_radii
from towerbench.robot.task_free_compiled import CONE_HALF_ANGLE, TILT_LENGTH, TaskFreeEdge, in_cone
from towerbench.types import BoolArray, FloatArray, State
from towerbench.world import World

COLLISION_BACKENDS = ("fast", "exact")
#: Longest distance any arm point may move between two checked configurations (m).
DEFAULT_MAX_SWEEP = 0.0025
#: How far (m) a query's joint vector may put the tool from the query's position (frozen sets: < 1e-9 m).
JOINT_POSITION_TOL = 1e-3
#: Default execution threshold: a dense configuration below this fraction of ``C_MAX`` is singular (the
#: threshold of the simulated execution, :data:`towerbench.execution.SINGULAR_FRACTION`).
MANIPULABILITY_THRESHOLD = 0.05
#: ``Executability.reason`` values, in the order they are looked for at each dense configuration.
EXECUTION_FAILURES = ("discontinuous", "collision", "singular", "branch_flip")

__all__ = [
    "EXECUTION_FAILURES",
    "MANIPULABILITY_THRESHOLD",
    "MAX_LINK_RADIUS",
    "SPACES",
    "Executability",
    "PlanningProblem",
    "arm_reach",
    "joint_sweep_radii",
    "make_problem",
]


@dataclass(frozen=True)
class Executability:
    """Whether a geometric path can be executed: the verdict of :meth:`PlanningProblem.executability`.

    Attributes:
        executable: Every dense configuration is collision-free (exact checker), at or above the
            manipulability threshold, and on the start's IK branch.
        reason: ``None`` when executable, else the first failure along the motion, one of
            :data:`EXECUTION_FAILURES`: ``discontinuous`` (a task-space segment has no continuous IK at the
            resolution), ``collision``, ``singular`` (manipulability below the threshold) or ``branch_flip``
            (the IK branch changes between consecutive dense configurations: the motion crossed a singular
            set between them).
        index: Row of the dense path where the failure is (``-1`` when executable; the segment index for
            ``discontinuous``).
        min_manipulability: Smallest Yoshikawa manipulability over the dense path (NaN if there is none).
        threshold: The absolute manipulability threshold that was applied.
        n_dense: Number of dense configurations checked.
    """

    executable: bool
    reason: str | None
    index: int
    min_manipulability: float
    threshold: float
    n_dense: int


def arm_reach() -> float:
    """Distance from the shoulder (joint 2) to the farthest tool-tip position (m)."""
    return float(rb.MDH_A[2] + rb.MDH_D[3] + rb.MDH_D[5] + rb.TOOL_LENGTH)


class PlanningProblem:
    """A query of a region in one space, over a :class:`World`.

    Args:
        world: The world (owns the PyBullet client); the problem never exposes it to planners.
        query: The start/goal query.
        space: ``"task"``, ``"joint"`` or ``"task_free"``.
        max_sweep: Largest arm-point displacement between checked configurations (m).
        validate: Check start and goal on construction and raise :class:`InvalidStateError`.
        collision: ``"fast"`` (conservative numba sphere checker, the default for planning) or
            ``"exact"`` (PyBullet). Whatever the backend, :meth:`dense_check` uses the exact checker,
            and a fast-checked path that fails it is counted in ``n_disagreements``.
    """

    def __init__(
        self,
        world: World,
        query: Query,
        space: str = "task",
        max_sweep: float = DEFAULT_MAX_SWEEP,
        validate: bool = False,
        collision: str = "fast",
    ) -> None:
        if space not in SPACES:
            raise ConfigError(f"unknown space {space!r}; choose one of {SPACES}")
        if collision not in COLLISION_BACKENDS:
            raise ConfigError(f"unknown collision backend {collision!r}; choose one of {COLLISION_BACKENDS}")
        if not max_sweep > 0:
            raise ConfigError(f"max_sweep must be positive, got {max_sweep}")
        self._world = world
        self.collision = collision
        self._checker = world.fast_checker() if collision == "fast" else world
        self.n_disagreements = 0
        self.query = query
        self.space = space
        self.max_sweep = float(max_sweep)
        self._radii = joint_sweep_radii()
        self.n_collision_checks = 0
        self.n_motion_checks = 0
        self.n_ik_failures = 0
        base_rot = world.base_pose[:3, :3]
        self._tool_rot_base = base_rot.T @ np.asarray(query.tool_rotation, float)
        edge_cls = TaskFreeEdge if space == "task_free" else TaskEdge
        self._task_edge: TaskEdge | TaskFreeEdge = edge_cls(
            self._tool_rot_base, world.base_pose, query.branch, self._radii
        )
        if space != "joint":
            shoulder = world.base_pose[:3, :3] @ np.array([0.0, 0.0, rb.MDH_D[0]]) + world.base_pose[:3, 3]
            reach = arm_reach()
            self.lower = shoulder - reach
            self.upper = shoulder + reach
            self.start = np.asarray(query.start_position, float).copy()
            self.goal = np.asarray(query.goal_position, float).copy()
            if space == "task_free":  # the box |L a|, |L b| <= L cone (round cone: _in_bounds); tilt 0 at the ends
                w = CONE_HALF_ANGLE * TILT_LENGTH
                self.lower, self.upper = np.r_[self.lower, -w, -w], np.r_[self.upper, w, w]
                self.start, self.goal = np.r_[self.start, 0.0, 0.0], np.r_[self.goal, 0.0, 0.0]
            self.dim = len(self.lower)
            self.resolution = self.max_sweep
        else:
            self.dim = 6
            self.lower = np.asarray(rb.JOINT_LOWER, float).copy()
            self.upper = np.asarray(rb.JOINT_UPPER, float).copy()
            self.start = self._joints_or_ik(query.start_joints, query.start_position, "start")
            self.goal = self._joints_or_ik(query.goal_joints, query.goal_position, "goal")
            self.resolution = self.max_sweep / float(np.linalg.norm(self._radii))
        # the single-state paths (is_valid, is_motion_valid) compare bounds on Python floats: a numpy
        # call costs microseconds each, and BAS and OMPL's samplers test one state at a time
        self._lower_f = [float(v) for v in self.lower]
        self._upper_f = [float(v) for v in self.upper]
        self._pose_template = np.eye(4)[None].copy()  # _ik's per-row pose before the position is set
        self._pose_template[0, :3, :3] = self._tool_rot_base
        if validate:
            self.validate()

    # ------------------------------------------------------------------ helpers
    def _joints_or_ik(self, joints: FloatArray, position: FloatArray, which: str) -> FloatArray:
        """The query's joint vector (checked against its position), or IK where the query gives none."""
        joints = np.asarray(joints, float)
        if joints.shape == (6,) and np.isfinite(joints).all():
            err = float(np.linalg.norm(self._world.ee_position(joints) - np.asarray(position, float)))
            if err > JOINT_POSITION_TOL:
                raise QueryError(
                    f"query {self.query.name!r}: {which} joints reach a tool position {err * 1000:.1f} mm from the "
                    f"query's {which} position (tolerance {JOINT_POSITION_TOL * 1000:.1f} mm)"
                )
            return joints.copy()
        if not np.isnan(joints).all():  # Query.from_dict only leaves all-NaN for "no joints given"
            raise QueryError(f"query {self.query.name!r}: {which} joints must be 6 finite numbers")
        q = self._ik(np.asarray(position, float)[None])
        if q is None or not np.isfinite(q[0]).all():
            raise InvalidStateError(which, "unreachable", f"no IK on branch {self.query.branch}")
        return q[0]

    def _ik(self, positions: FloatArray) -> FloatArray | None:
        """IK on the query's branch for world positions ``(n, 3)``; rows that fail are NaN."""
        p_base = (positions - self._world.base_pose[:3, 3]) @ self._world.base_pose[:3, :3]
        t = np.repeat(self._pose_template, len(positions), axis=0)
        t[:, :3, 3] = p_base
        q, ok = ik_branch_compiled(t, self.query.branch)
        q[~ok] = np.nan
        return q

    def validate(self) -> None:
        """Raise :class:`InvalidStateError` if start or goal is out of bounds, unreachable or in collision."""
        for which, x in (("start", self.start), ("goal", self.goal)):
            if np.any(x < self.lower - 1e-12) or np.any(x > self.upper + 1e-12):
                reason = "joint_limits" if self.space == "joint" else "out_of_bounds"
                raise InvalidStateError(which, reason, f"{np.round(x, 4).tolist()}")
            q = self.to_joints(x)
            if q is None:
                raise InvalidStateError(which, "unreachable", f"no IK on branch {self.query.branch} within limits")
            if self._world.in_collision(q) or self._checker.in_collision(q):
                contacts = self._world.contacts(q)
                detail = ", ".join(f"{a}–{m} {d * 1000:.1f} mm" for a, m, d in contacts[:3]) or "self-collision"
                raise InvalidStateError(which, "collision", detail)

    # ------------------------------------------------------------------ ProblemAPI
    def to_joints(self, x: State) -> FloatArray | None:
        """Joint vector of state ``x`` (task, task_free: IK on the query's branch), or None if unreachable."""
        if self.space == "joint":
            return np.asarray(x, float)
        return self._task_edge.ik(x)

    def to_joints_batch(self, xs: FloatArray) -> FloatArray:
        """Joint vectors of rows of ``xs``; rows without IK are NaN."""
        xs = np.atleast_2d(np.asarray(xs, float))
        if self.space == "task_free":
            return self._task_edge.ik_batch(xs)  # type: ignore[union-attr]
        return xs.copy() if self.space == "joint" else self._ik(xs)

    def ee_position(self, x: State) -> FloatArray:
        """Tool-tip world position of state ``x`` (or of the rows of a batch)."""
        if self.space == "joint":
            return self._world.ee_position(np.asarray(x))
        return np.asarray(x, float)[..., :3].copy()

    def _in_bounds(self, xs: FloatArray) -> BoolArray:
        ok = np.all((xs >= self.lower) & (xs <= self.upper), axis=1)
        return ok & in_cone(xs) if self.space == "task_free" else ok

    def _in_bounds_one(self, x: FloatArray) -> bool:
        """:meth:`_in_bounds` of one state on Python floats (NaN fails every comparison, as in the batch)."""
        for v, lo, hi in zip(x.tolist(), self._lower_f, self._upper_f, strict=True):
            if not lo <= v <= hi:
                return False
        return self.space != "task_free" or bool(in_cone(x[None])[0])

    def is_valid(self, x: State) -> bool:
        x = np.asarray(x, float)
        if x.shape != (self.dim,):
            return bool(self.is_valid_batch(x[None])[0])
        # the same tests and numerics as is_valid_batch on one row, without its array bookkeeping
        self.n_collision_checks += 1
        if not self._in_bounds_one(x):
            return False
        q = self.to_joints_batch(x[None])[0]
        if np.isnan(q).any():
            return False
        return not self._checker.in_collision(q)

    def is_valid_batch(self, xs: FloatArray) -> BoolArray:
        xs = np.atleast_2d(np.asarray(xs, float))
        self.n_collision_checks += len(xs)
        ok = self._in_bounds(xs) & np.isfinite(xs).all(axis=1)
        qs = self.to_joints_batch(xs)
        ok &= ~np.isnan(qs).any(axis=1)
        idx = np.flatnonzero(ok)
        if len(idx):
            ok[idx] = ~self._checker.in_collision_batch(qs[idx])
        return ok

    def sweep(self, dq: FloatArray) -> FloatArray:
        """Global conservative bound on arm-point displacement for joint steps ``dq`` (rows).

        Task-space edges use the tighter :func:`towerbench.robot.sweep.edge_sweeps` instead."""
        return np.abs(np.atleast_2d(dq)) @ self._radii

    def edge_joints(self, a: State, b: State, max_sweep: float | None = None) -> FloatArray | None:
        """Joint configurations to check along the straight motion a→b, or None if it is infeasible.

        Consecutive configurations move no arm point more than ``max_sweep``.
        """
        max_sweep = self.max_sweep if max_sweep is None else max_sweep
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        if self.space == "joint":
            n = max(1, math.ceil(float(self.sweep(b - a)[0]) / max_sweep))
            t = np.linspace(0.0, 1.0, n + 1)[:, None]
            return a + t * (b - a)
        qs, status = self._task_edge.joints(a, b, max_sweep)
        if status == 1:
            self.n_ik_failures += 1
        return qs if status == 0 else None

    def edge_joints_reference(self, a: State, b: State, max_sweep: float | None = None) -> FloatArray | None:
        """Numpy reference of the task-space :meth:`edge_joints` (same refinement; used by the tests)."""
        max_sweep = self.max_sweep if max_sweep is None else max_sweep
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        if self.space == "task_free":
            return self._task_edge.joints_reference(a, b, max_sweep)  # type: ignore[union-attr]
        # task space: sample the segment, refine where the arm may move too far per step (the
        # configuration-dependent bound); vectorized subdivision (segments needing k parts get k-1 samples)
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_sweep))
        t = np.linspace(0.0, 1.0, n + 1)
        n_coarse = n + 1
        for _ in range(8):
            qs = self._ik(a + t[:, None] * (b - a))
            if np.isnan(qs).any():
                self.n_ik_failures += 1
                return None
            k = np.ceil(edge_sweeps(qs, self._radii) / max_sweep).astype(int)
            if (k <= 1).all():
                return qs
            t = subdivide(t, k, n_coarse)  # None: IK jumps (a branch discontinuity) or too many samples
            if t is None:
                return None
        return None

    def _configs_free(self, qs: FloatArray, chunk: int = 32) -> bool:
        if self.collision == "fast":
            before = self._checker.n_checks
            free = self._checker.edge_free(qs)
            self.n_collision_checks += self._checker.n_checks - before
            return free
        # ends first, then bisect inward, in batches: collisions are found early on average
        order = bisection_order(len(qs))
        w = self._world
        for k in range(0, len(order), chunk):
            idx = order[k : k + chunk]
            self.n_collision_checks += len(idx)
            if w.in_collision_batch(qs[idx]).any():
                return False
        return True

    def is_motion_valid(self, a: State, b: State) -> bool:
        self.n_motion_checks += 1
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        if a.shape != (self.dim,) or b.shape != (self.dim,):
            if not self._in_bounds(np.stack([a, b])).all():
                return False
        elif not (self._in_bounds_one(a) and self._in_bounds_one(b)):
            return False
        if self.space != "joint":
            return self._task_motion_valid(a, b)
        qs = self.edge_joints(a, b)
        return qs is not None and self._configs_free(qs)

    def _task_motion_valid(self, a: FloatArray, b: FloatArray) -> bool:
        # early out: the unrefined samples (one per max_sweep of tool travel) are configurations of the
        # motion too, and most invalid motions already collide at one of them; only then refine (most of
        # the IK work) and check the added samples
        t, coarse, status = self._task_edge.coarse(a, b, self.max_sweep)
        if status != 0:
            self.n_ik_failures += 1
            return False
        if not self._configs_free(coarse):
            return False
        qs, new, status = self._task_edge.refine(a, b, t, coarse, self.max_sweep)
        if status == 1:
            self.n_ik_failures += 1
        return status == 0 and self._configs_free(qs[new])

    def is_motion_valid_batch(self, a: FloatArray, b: FloatArray) -> BoolArray:
        a = np.atleast_2d(a)
        b = np.atleast_2d(b)
        return np.array([self.is_motion_valid(x, y) for x, y in zip(a, b, strict=False)], dtype=bool)

    def distance(self, a: State, b: State) -> float:
        return float(np.linalg.norm(np.asarray(a, float) - np.asarray(b, float)))

    def sample(self, rng: np.random.Generator) -> State:
        x = rng.uniform(self.lower, self.upper)
        while self.space == "task_free" and not in_cone(x)[0]:  # uniform in the round cone (π/4 accepted)
            x[3:] = rng.uniform(self.lower[3:], self.upper[3:])
        return x

    def jacobian(self, q: FloatArray) -> FloatArray:
        """Geometric Jacobian (base frame, rows linear; angular) at the tool tip."""
        return rb.jacobian(np.asarray(q, float))

    def manipulability(self, q: FloatArray) -> float:
        return manipulability_compiled(q)

    def manipulability_batch(self, qs: FloatArray) -> FloatArray:
        """Yoshikawa manipulability of rows of ``qs``."""
        return np.asarray(rb.manipulability(np.atleast_2d(np.asarray(qs, float))), float)

    @property
    def manipulability_max(self) -> float:
        return float(rb.C_MAX)

    def clearance(self, x: State) -> float:
        q = self.to_joints(x)
        return -math.inf if q is None else self._world.clearance(q)

    def dense_check(self, path: FloatArray) -> tuple[bool, int]:
        """Re-check a path with the exact PyBullet checker at half the planning resolution.

        A failure of a path planned with the fast checker is a checker disagreement: it is counted in
        ``n_disagreements`` (it should never happen, the fast checker being conservative).
        """
        ok, index = self._dense_check(path)
        if not ok and self.collision == "fast":
            self.n_disagreements += 1
        return ok, index

    def _dense_check(self, path: FloatArray) -> tuple[bool, int]:
        path = np.atleast_2d(np.asarray(path, float))
        if len(path) == 0 or not np.allclose(path[0], self.start) or not np.allclose(path[-1], self.goal):
            return False, 0
        q0 = self.to_joints(path[0])
        if q0 is None or self._world.in_collision(q0):
            return False, 0
        for i in range(len(path) - 1):
            qs = self.edge_joints(path[i], path[i + 1], self.max_sweep / 2)
            if qs is None or self._world.in_collision_batch(qs).any():
                return False, i
        return True, -1

    def path_joints(self, path: FloatArray, max_sweep: float | None = None) -> FloatArray:
        """The densely interpolated joint path along planning-space waypoints (for metrics/execution)."""
        path = np.atleast_2d(np.asarray(path, float))
        out = [self.to_joints(path[0])[None]]
        for i in range(len(path) - 1):
            if self.space == "task_free":  # continue from the previous configuration (joints 4, 6 unwrapped)
                ms = self.max_sweep if max_sweep is None else max_sweep
                qs, status = self._task_edge.joints(path[i], path[i + 1], ms, out[-1][-1])  # type: ignore[call-arg]
                qs = qs if status == 0 else None
            else:
                qs = self.edge_joints(path[i], path[i + 1], max_sweep)
            if qs is None:
                raise InvalidStateError("path", "unreachable", f"segment {i} has no continuous IK")
            out.append(qs[1:])
        return np.concatenate(out)

    def executability(
        self, path: FloatArray, threshold: float = MANIPULABILITY_THRESHOLD, check_collision: bool = True
    ) -> Executability:
        """Check that a planning-space path is executable along its dense motion, not only at its waypoints.

        The dense motion is :meth:`path_joints` at the problem's resolution (``max_sweep``): the IK samples
        of each straight tool segment in task space, each joint segment subdivided so that no arm point
        moves more than ``max_sweep`` per step in joint space. Every dense configuration must be free under
        the exact checker, have manipulability ``>= threshold · C_MAX``, and stay on the IK branch of the
        first one (:func:`towerbench.robot.kinematics.branch_of`): consecutive samples on different branches
        mean the motion crossed a singular set between them, however far from it the samples are.

        Args:
            path: ``(n, dim)`` planning-space waypoints from start to goal.
            threshold: Manipulability threshold as a fraction of ``C_MAX`` (in ``[0, 1)``).
            check_collision: Re-check the dense configurations with the exact checker (skip only where the
                caller has just done so, e.g. after :meth:`dense_check`).

        Raises:
            ConfigError: ``threshold`` outside ``[0, 1)``.
        """
        if not (isinstance(threshold, (int, float)) and 0.0 <= threshold < 1.0):
            raise ConfigError(f"manipulability threshold must be a fraction of C_MAX in [0, 1), got {threshold!r}")
        limit = float(threshold) * float(rb.C_MAX)
        path = np.atleast_2d(np.asarray(path, float))
        try:
            dense = self.path_joints(path)
        except InvalidStateError:
            seg = next(
                (i for i in range(len(path) - 1) if self.edge_joints(path[i], path[i + 1]) is None), len(path) - 1
            )
            return Executability(False, "discontinuous", seg, math.nan, limit, 0)
        manip = self.manipulability_batch(dense)
        branches = np.asarray(rb.branch_of(dense), int)
        bad = {
            "collision": self._world.in_collision_batch(dense) if check_collision else np.zeros(len(dense), bool),
            "singular": manip < limit,
            "branch_flip": np.r_[False, branches[1:] != branches[0]],
        }
        first = {name: int(np.argmax(mask)) for name, mask in bad.items() if mask.any()}
        min_m = float(manip.min())
        if not first:
            return Executability(True, None, -1, min_m, limit, len(dense))
        # the earliest failure along the motion; at one row the order of EXECUTION_FAILURES decides
        reason = min(first, key=lambda k: (first[k], EXECUTION_FAILURES.index(k)))
        return Executability(False, reason, first[reason], min_m, limit, len(dense))

    @property
    def world(self) -> World:
        """The underlying world (for the benchmark, rendering and execution; not for planners)."""
        return self._world


def make_problem(
    region: int | str = 2,
    query: int | Query = 0,
    space: str = "task",
    margin: float = 0.005,
    world: World | None = None,
    validate: bool = True,
    **kwargs: float | str,
) -> PlanningProblem:
    """Build the planning problem for ``(region, query, space, margin)``.

    Args:
        region: Region id or name.
        query: Index into the region's frozen query set, or a :class:`Query`.
        space: ``"task"``, ``"joint"`` or ``"task_free"``.
        margin: Collision margin (m) when a new world is created.
        world: Reuse this world (its region and margin win) instead of creating one.
        validate: Raise :class:`InvalidStateError` for an invalid start or goal.
        **kwargs: Passed to :class:`PlanningProblem` (e.g. ``max_sweep``, ``collision``).

    Raises:
        UnknownRegionError, QueryError, InvalidStateError, ConfigError.
    """
    if not isinstance(query, Query) and (isinstance(query, bool) or not isinstance(query, (int, np.integer))):
        raise QueryError(f"query must be a query index (int) or a Query, got {query!r}")
    if world is None:
        world = World(region, margin=margin)
    q = query if isinstance(query, Query) else get_query(world.region.id, int(query))
    return PlanningProblem(world, q, space, validate=validate, **kwargs)
