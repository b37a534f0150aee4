"""The bridge from a :class:`~towerbench.problem_api.ProblemAPI` to OMPL (the ``ompl`` 2.0.1 PyPI wheel).

What the OMPL plugins (:mod:`towerbench.planners.ompl_planners`) share: the state space and validity
checkers, the termination condition, seeding and the status map.

How the problem reaches OMPL:

* Space: ``ob.RealVectorStateSpace(problem.dim)`` with the problem's bounds, in every space: ``task`` (3-D),
  ``joint`` (6-D) and ``task_free`` (5-D, whose tilt coordinates are angles times a length, so OMPL's Euclidean
  metric and path length are the space's own metric, in metres).
* States: ``problem.is_valid`` as a plain Python validity checker.
* Motions: a Python subclass of ``ob.MotionValidator`` that calls ``problem.is_motion_valid``, so edges are
  checked exactly at ``problem.resolution`` by the problem itself (the wheel's trampoline forwards both C++
  ``checkMotion`` overloads to the two-argument Python override; the ``lastValid`` out-parameter is then
  left at OMPL's initial value, i.e. "nothing valid", which is conservative). The space's longest valid
  segment is also set to ``problem.resolution`` for OMPL code that discretizes motions itself.
* Objective: path length (``ob.PathLengthOptimizationObjective``).

Termination, from the search's :class:`~towerbench.planner.Deadline` (the plugins keep no clock):

* Most planners get one Python ``ob.PlannerTerminationCondition`` (:class:`Monitor`) that polls the
  deadline, counts its own evaluations for ``max_iterations`` exactly like OMPL's C++
  ``IterationTerminationCondition`` (one evaluation per planner loop iteration for most planners; batch
  planners such as FMT/BITstar evaluate it more than once per batch), and stops at the first solution for
  ``stop_at_first`` (``bestCost()`` finite or ``pdef.hasExactSolution()``; AORRTC ignores the objective's
  cost threshold, so this is what stops it).
* PRM and PRMstar evaluate the termination condition from a second C++ thread while the solving thread
  holds the GIL: a Python condition deadlocks them (observed). They get C++ conditions only: a timed one
  for the deadline's remaining time and ``exactSolnPlannerTerminationCondition``; ``max_iterations`` alone
  raises :class:`~towerbench.errors.ConfigError` for them. Their solution thread also makes them
  non-reproducible even with a fixed seed. OMPL converts a timed condition's duration to clock ticks added
  to the current time, which overflows beyond ~7·10⁹ s (``time_limit=9e9`` stopped at once): the
  remaining time is clamped to :data:`MAX_TIMED_S`.
* ``stop_at_first`` also sets the objective's cost threshold to ``inf`` (optimizing planners stop at the
  first exact solution).

Anytime progress: the wheel cannot bind ``ProblemDefinition.setIntermediateSolutionCallback`` (its
``std::function`` over ``const State*`` vectors has no type caster), so progress comes from polling
``bestCost()`` in the Python termination condition; planners without ``bestCost()`` report the solve time
as the first-solution time.

Seeding: OMPL has one process-wide seed generator; ``ompl.util.RNG.setSeed`` is ignored (with an error
log) once any OMPL RNG exists. :func:`seed_ompl` therefore seeds at most once per process, and each solve
derives a seed from the ``numpy`` generator it gets and offers it to :func:`seed_ompl`; only the first
solve in a process is seeded by it. Bit-identical results need a fresh process per trial (or a fixed trial
order per process) *and* a first-solution (or iteration) stop, because a time limit cuts the search at a
wall-clock-dependent point.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import ompl.base as ob
import ompl.util as ou

from towerbench.errors import ConfigError
from towerbench.planner import Deadline, Status
from towerbench.problem_api import ProblemAPI
from towerbench.types import FloatArray, ProgressCallback

log = logging.getLogger(__name__)

#: OMPL's default console verbosity is INFO (a few lines per solve); keep warnings and errors only.
ou.setLogLevel(ou.LogLevel.LOG_WARN)

#: Longest duration handed to an OMPL timed condition (~116 days; OMPL's tick conversion overflows ~7e9 s).
MAX_TIMED_S = 1e7

# OMPL's seed generator is process-wide C++ state; this flag mirrors it (set once OMPL may have drawn).
_OMPL_STATE = {"rng_started": False}

STATUS_MAP = {
    ob.PlannerStatus.EXACT_SOLUTION: Status.EXACT,
    ob.PlannerStatus.APPROXIMATE_SOLUTION: Status.APPROXIMATE,
    ob.PlannerStatus.TIMEOUT: Status.TIMEOUT,
    ob.PlannerStatus.INVALID_START: Status.INVALID_START,
    ob.PlannerStatus.INVALID_GOAL: Status.INVALID_GOAL,
    ob.PlannerStatus.ABORT: Status.TIMEOUT,  # stopped by its termination condition without a path
    ob.PlannerStatus.INFEASIBLE: Status.NO_PATH,  # the planner decided the problem is infeasible
    ob.PlannerStatus.CRASH: Status.CRASH,
}


def seed_ompl(seed: int) -> bool:
    """Seed OMPL's process-wide RNG if no OMPL sampler has been created yet in this process.

    Args:
        seed: A positive integer (OMPL replaces 0 by 1).

    Returns:
        Whether the seed took effect. False after the first call (or first OMPL planner) in a process,
        and also when something outside this module already started OMPL's RNG (detected through
        ``RNG.getSeed()``).
    """
    if _OMPL_STATE["rng_started"]:
        return False
    _OMPL_STATE["rng_started"] = True
    seed = int(seed) or 1
    ou.RNG.setSeed(seed)
    return int(ou.RNG.getSeed()) == seed


def set_ompl_log_level(level: ou.LogLevel) -> None:
    """Set OMPL's console verbosity (e.g. ``ompl.util.LogLevel.LOG_NONE``); WARN by default."""
    ou.setLogLevel(level)


def to_array(state: Any, dim: int) -> FloatArray:
    """An OMPL real-vector state as a numpy vector."""
    return np.array([state[i] for i in range(dim)], dtype=float)


class Guard:
    """Keeps the first Python exception raised inside an OMPL callback (OMPL must not see it)."""

    def __init__(self) -> None:
        self.error: BaseException | None = None


class ProblemMotionValidator(ob.MotionValidator):
    """Edge checks by the problem itself, at exactly ``problem.resolution``."""

    def __init__(self, si: ob.SpaceInformation, problem: ProblemAPI, guard: Guard) -> None:
        super().__init__(si)
        self._problem = problem
        self._dim = problem.dim
        self._guard = guard

    def checkMotion(self, s1: Any, s2: Any, *_: Any) -> bool:  # noqa: N802 (OMPL's name)
        try:
            return bool(self._problem.is_motion_valid(to_array(s1, self._dim), to_array(s2, self._dim)))
        except Exception as err:  # noqa: BLE001 - re-raised after solve()
            self._guard.error = self._guard.error or err
            return False


@dataclass
class OMPLSetup:
    """The OMPL objects of one problem (kept together: OMPL holds raw pointers to the Python ones)."""

    space: ob.RealVectorStateSpace
    si: ob.SpaceInformation
    pdef: ob.ProblemDefinition
    objective: ob.OptimizationObjective
    validator: ProblemMotionValidator
    guard: Guard


def setup_problem(problem: ProblemAPI, stop_at_first: bool) -> OMPLSetup:
    """The space, validity checkers, start/goal and objective of ``problem`` (see the module docstring)."""
    dim = int(problem.dim)
    guard = Guard()
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(problem.lower[i]))
        bounds.setHigh(i, float(problem.upper[i]))
    space.setBounds(bounds)
    extent = float(space.getMaximumExtent())
    space.setLongestValidSegmentFraction(min(1.0, float(problem.resolution) / extent))
    si = ob.SpaceInformation(space)

    def is_valid(state: Any) -> bool:
        try:
            return bool(problem.is_valid(to_array(state, dim)))
        except Exception as err:  # noqa: BLE001 - re-raised after solve()
            guard.error = guard.error or err
            return False

    si.setStateValidityChecker(is_valid)
    validator = ProblemMotionValidator(si, problem, guard)
    si.setMotionValidator(validator)
    si.setup()

    start, goal = space.allocState(), space.allocState()
    for i in range(dim):
        start[i] = float(problem.start[i])
        goal[i] = float(problem.goal[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    objective = ob.PathLengthOptimizationObjective(si)
    if stop_at_first:
        objective.setCostThreshold(ob.Cost(math.inf))
    pdef.setOptimizationObjective(objective)
    return OMPLSetup(space, si, pdef, objective, validator, guard)


class Monitor:
    """Python termination condition: the deadline, the iteration cap, the first-solution stop, progress.

    Args:
        planner: The OMPL planner (polled for ``bestCost()`` where it has one).
        pdef: Its problem definition.
        deadline: The search's deadline (with its budget).
        guard: Collects exceptions raised in OMPL callbacks (one stops the search).
        progress: Called with ``(elapsed_s, best_cost)`` on every improvement.
    """

    def __init__(
        self,
        planner: Any,
        pdef: ob.ProblemDefinition,
        deadline: Deadline,
        guard: Guard,
        progress: ProgressCallback | None,
    ) -> None:
        self.planner = planner
        self.pdef = pdef
        self.deadline = deadline
        self.budget = deadline.budget
        self.guard = guard
        self.callback = progress
        self.has_best_cost = hasattr(planner, "bestCost")
        self.evaluations = 0
        self.first_solution_time: float | None = None
        self.progress: list[tuple[float, float]] = []

    def record(self, t: float, cost: float) -> None:
        """Note a solution of ``cost`` found at ``t`` seconds (progress only on improvement)."""
        if self.first_solution_time is None:
            self.first_solution_time = t
        if not self.progress or cost < self.progress[-1][1]:
            self.progress.append((t, cost))
            if self.callback is not None:
                self.callback(t, cost)

    def __call__(self) -> bool:
        self.evaluations += 1
        try:
            if self.has_best_cost:
                cost = float(self.planner.bestCost().value())
                if math.isfinite(cost):
                    self.record(self.deadline.elapsed(), cost)
            elif self.first_solution_time is None and self.pdef.hasExactSolution():
                self.first_solution_time = self.deadline.elapsed()
        except Exception as err:  # noqa: BLE001 - re-raised after solve()
            self.guard.error = self.guard.error or err
        if self.guard.error is not None or self.deadline.expired():
            return True
        if self.budget.stop_at_first and self.first_solution_time is not None:
            return True
        return self.budget.max_iterations is not None and self.evaluations >= self.budget.max_iterations


def termination(
    label: str, pdef: ob.ProblemDefinition, deadline: Deadline, monitor: Monitor, threaded: bool
) -> ob.PlannerTerminationCondition:
    """The termination condition of one solve, from ``deadline`` (see the module docstring).

    Args:
        label: The planner, for messages.
        pdef: The problem definition (for the C++ first-solution condition).
        deadline: The search's deadline.
        monitor: The Python condition (used unless ``threaded``).
        threaded: The planner evaluates its condition from a second thread: C++ conditions only.

    Raises:
        ConfigError: A threaded planner with neither a time limit nor ``stop_at_first``.
    """
    if not threaded:
        return ob.PlannerTerminationCondition(monitor)
    budget = deadline.budget
    conds = []
    if math.isfinite(budget.time_limit):
        conds.append(ob.timedPlannerTerminationCondition(min(deadline.remaining(), MAX_TIMED_S)))
    if budget.stop_at_first:
        conds.append(ob.exactSolnPlannerTerminationCondition(pdef))
    if not conds:
        raise ConfigError(f"{label} cannot honour max_iterations from Python; give a time limit or stop_at_first")
    if budget.max_iterations is not None:
        log.warning("%s ignores max_iterations (threaded OMPL planner)", label)
    ptc = conds[0]
    for c in conds[1:]:
        ptc = ob.plannerOrTerminationCondition(ptc, c)
    return ptc
