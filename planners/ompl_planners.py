"""OMPL geometric planners (the ``ompl`` 2.0.1 PyPI wheel, nanobind bindings) as towerbench plugins.

One base class, :class:`OMPLPlanner`, builds the OMPL problem from a
:class:`~towerbench.problem_api.ProblemAPI` and maps the result back; each subclass only names the OMPL
class and its parameters.

How the problem reaches OMPL:

* Space: ``ob.RealVectorStateSpace(problem.dim)`` with the problem's bounds.
* States: ``problem.is_valid`` as a plain Python validity checker.
* Motions: a Python subclass of ``ob.MotionValidator`` that calls ``problem.is_motion_valid``, so edges are
  checked exactly at ``problem.resolution`` by the problem itself (the wheel's trampoline forwards both C++
  ``checkMotion`` overloads to the two-argument Python override; the ``lastValid`` out-parameter is then
  left at OMPL's initial value, i.e. "nothing valid", which is conservative). The space's longest valid
  segment is also set to ``problem.resolution`` for OMPL code that discretizes motions itself.
* Objective: path length (``ob.PathLengthOptimizationObjective``).

Budgets:

* ``time_limit``: ``ob.timedPlannerTerminationCondition``.
* ``stop_at_first``: the objective's cost threshold is set to ``inf`` (optimizing planners stop at the first
  exact solution). AORRTC ignores the threshold, so a Python termination condition also stops every
  planner as soon as one exists (``bestCost()`` finite or ``pdef.hasExactSolution()``).
* ``max_iterations``: the wheel has no iteration condition, so a Python termination condition counts its own
  evaluations, exactly like OMPL's C++ ``IterationTerminationCondition`` (one evaluation per planner loop
  iteration for most planners; batch planners such as FMT/BITstar evaluate it more than once per batch).
* PRM and PRMstar evaluate the termination condition from a second C++ thread while the solving thread
  holds the GIL: a Python condition deadlocks them (observed). They only get C++ conditions (time,
  ``exactSolnPlannerTerminationCondition``); ``max_iterations`` alone raises :class:`ConfigError` for them.
  Their solution thread also makes them non-reproducible even with a fixed seed.

Results: OMPL's exact waypoints are returned unchanged (the base class re-checks them densely); an
approximate solution is a failure (``Status.APPROXIMATE``). The wheel cannot bind
``ProblemDefinition.setIntermediateSolutionCallback`` (its ``std::function`` over ``const State*`` vectors
has no type caster), so anytime progress comes from polling ``bestCost()`` in the Python termination
condition; planners without ``bestCost()`` report the solve time as the first-solution time.
``ParamSet`` is not bound either (``planner.params()`` fails to convert), so parameters go through the typed
setters.

Seeding: OMPL has one process-wide seed generator; ``ompl.util.RNG.setSeed`` is ignored (with an error
log) once any OMPL RNG exists. :func:`seed_ompl` therefore seeds at most once per process, and each
``_solve`` derives a seed from the ``numpy`` generator it gets and offers it to :func:`seed_ompl`; only the
first solve in a process is seeded by it. Bit-identical results need a fresh process per trial (or a fixed
trial order per process) *and* a first-solution (or iteration) stop, because a time limit cuts the search
at a wall-clock-dependent point.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, ClassVar

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from towerbench.errors import ConfigError
from towerbench.planner import Budget, Planner, PlanResult, Status
from towerbench.problem_api import ProblemAPI
from towerbench.types import FloatArray, ProgressCallback

log = logging.getLogger(__name__)

#: OMPL's default console verbosity is INFO (a few lines per solve); keep warnings and errors only.
ou.setLogLevel(ou.LogLevel.LOG_WARN)

# OMPL's seed generator is process-wide C++ state; this flag mirrors it (set once OMPL may have drawn).
_OMPL_STATE = {"rng_started": False}

_STATUS_MAP = {
    ob.PlannerStatus.EXACT_SOLUTION: Status.EXACT,
    ob.PlannerStatus.APPROXIMATE_SOLUTION: Status.APPROXIMATE,
    ob.PlannerStatus.TIMEOUT: Status.TIMEOUT,
    ob.PlannerStatus.INVALID_START: Status.INVALID_START,
    ob.PlannerStatus.INVALID_GOAL: Status.INVALID_GOAL,
    ob.PlannerStatus.ABORT: Status.TIMEOUT,  # stopped by its termination condition without a path
    ob.PlannerStatus.INFEASIBLE: Status.TIMEOUT,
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


def _to_array(state: Any, dim: int) -> FloatArray:
    return np.array([state[i] for i in range(dim)], dtype=float)


class _Guard:
    """Keeps the first Python exception raised inside an OMPL callback (OMPL must not see it)."""

    def __init__(self) -> None:
        self.error: BaseException | None = None


class _ProblemMotionValidator(ob.MotionValidator):
    """Edge checks by the problem itself, at exactly ``problem.resolution``."""

    def __init__(self, si: ob.SpaceInformation, problem: ProblemAPI, guard: _Guard) -> None:
        super().__init__(si)
        self._problem = problem
        self._dim = problem.dim
        self._guard = guard

    def checkMotion(self, s1: Any, s2: Any, *_: Any) -> bool:  # noqa: N802 (OMPL's name)
        try:
            return bool(self._problem.is_motion_valid(_to_array(s1, self._dim), _to_array(s2, self._dim)))
        except Exception as err:  # noqa: BLE001 - re-raised after solve()
            self._guard.error = self._guard.error or err
            return False


class _Monitor:
    """Python termination condition: iteration cap, first-solution stop, anytime progress polling."""

    def __init__(
        self,
        planner: Any,
        pdef: ob.ProblemDefinition,
        budget: Budget,
        t0: float,
        guard: _Guard,
        progress: ProgressCallback | None,
    ) -> None:
        self.planner = planner
        self.pdef = pdef
        self.budget = budget
        self.t0 = t0
        self.guard = guard
        self.callback = progress
        self.has_best_cost = hasattr(planner, "bestCost")
        self.evaluations = 0
        self.first_solution_time: float | None = None
        self.progress: list[tuple[float, float]] = []

    def record(self, t: float, cost: float) -> None:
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
                    self.record(time.perf_counter() - self.t0, cost)
            elif self.first_solution_time is None and self.pdef.hasExactSolution():
                self.first_solution_time = time.perf_counter() - self.t0
        except Exception as err:  # noqa: BLE001 - re-raised after solve()
            self.guard.error = self.guard.error or err
        if self.guard.error is not None:
            return True
        if self.budget.stop_at_first and self.first_solution_time is not None:
            return True
        return self.budget.max_iterations is not None and self.evaluations >= self.budget.max_iterations


class OMPLPlanner(Planner):
    """Base class of the OMPL plugins: subclasses set :attr:`ompl_class`, :attr:`defaults`, :attr:`setters`.

    Parameters (``defaults``) are OMPL's own defaults; ``range = 0`` means OMPL's automatic range
    (0.2 × the space's maximum extent). A ``None`` value leaves OMPL's default untouched.
    """

    #: Name of the class in ``ompl.geometric``.
    ompl_class: ClassVar[str] = ""
    #: towerbench parameter name → OMPL setter method.
    setters: ClassVar[dict[str, str]] = {}
    #: Planner evaluates the termination condition from a second thread (no Python condition allowed).
    threaded_ptc: ClassVar[bool] = False

    def _converted_params(self) -> dict[str, Any]:
        """Parameter values cast to the type of their default (raises before any OMPL object exists)."""
        out: dict[str, Any] = {}
        for key, value in self.params.items():
            if value is None:
                continue
            default = self.defaults[key]
            try:
                if isinstance(default, bool):
                    if not isinstance(value, (bool, int, np.bool_)):
                        raise TypeError("expected a boolean")
                    value = bool(value)
                elif isinstance(default, int):
                    value = int(value)
                elif isinstance(default, float):
                    value = float(value)
            except (TypeError, ValueError) as err:
                raise ConfigError(f"{type(self).__name__}: bad value {value!r} for {key!r}: {err}") from err
            out[key] = value
        return out

    def _make_ompl_planner(self, si: ob.SpaceInformation, values: dict[str, Any]) -> Any:
        # values are validated first: an AORRTC destroyed before setup() segfaults in this wheel
        planner = getattr(og, self.ompl_class)(si)
        for key, value in values.items():
            getattr(planner, self.setters[key])(value)
        return planner

    def _termination(self, pdef: ob.ProblemDefinition, budget: Budget, monitor: _Monitor) -> Any:
        conds = []
        if math.isfinite(budget.time_limit):
            conds.append(ob.timedPlannerTerminationCondition(float(budget.time_limit)))
        if self.threaded_ptc:
            if budget.stop_at_first:
                conds.append(ob.exactSolnPlannerTerminationCondition(pdef))
            if not conds:
                raise ConfigError(
                    f"{type(self).__name__}: OMPL's {self.ompl_class} cannot honour max_iterations "
                    "from Python; give a time limit or stop_at_first"
                )
            if budget.max_iterations is not None:
                log.warning("%s ignores max_iterations (threaded OMPL planner)", self.ompl_class)
        else:
            conds.append(ob.PlannerTerminationCondition(monitor))
        ptc = conds[0]
        for c in conds[1:]:
            ptc = ob.plannerOrTerminationCondition(ptc, c)
        return ptc

    def _solve(
        self,
        problem: ProblemAPI,
        budget: Budget,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        # seed before any OMPL object exists: spaces and planners may create samplers/RNGs
        values = self._converted_params()
        seed = int(rng.integers(1, 2**31 - 1))
        seeded = seed_ompl(seed)
        t0 = time.perf_counter()
        dim = int(problem.dim)
        checks0, motions0 = problem.n_config_checks, problem.n_motion_checks
        guard = _Guard()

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
                return bool(problem.is_valid(_to_array(state, dim)))
            except Exception as err:  # noqa: BLE001 - re-raised after solve()
                guard.error = guard.error or err
                return False

        si.setStateValidityChecker(is_valid)
        validator = _ProblemMotionValidator(si, problem, guard)
        si.setMotionValidator(validator)
        si.setup()

        start, goal = space.allocState(), space.allocState()
        for i in range(dim):
            start[i] = float(problem.start[i])
            goal[i] = float(problem.goal[i])
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal)
        objective = ob.PathLengthOptimizationObjective(si)
        if budget.stop_at_first:
            objective.setCostThreshold(ob.Cost(math.inf))
        pdef.setOptimizationObjective(objective)

        planner = self._make_ompl_planner(si, values)
        planner.setProblemDefinition(pdef)
        planner.setup()
        monitor = _Monitor(planner, pdef, budget, t0, guard, progress)
        ptc = self._termination(pdef, budget, monitor)
        ompl_status = planner.solve(ptc)
        elapsed = time.perf_counter() - t0
        if guard.error is not None:
            raise guard.error

        status = _STATUS_MAP.get(ompl_status.getStatus(), Status.CRASH)
        if status is Status.EXACT and not pdef.hasExactSolution():
            status = Status.APPROXIMATE
        path: FloatArray | None = None
        cost: float | None = None
        extra: dict[str, Any] = {
            "ompl_planner": self.ompl_class,
            "ompl_params": dict(self.params),
            "ompl_status": ompl_status.asString(),
            "ompl_seed": seed,
            "ompl_seeded": seeded,
            "collision_checks": problem.n_config_checks - checks0,
            "motion_checks": problem.n_motion_checks - motions0,
            "longest_valid_segment": float(space.getLongestValidSegmentLength()),
            "ptc_evaluations": monitor.evaluations,
        }
        if status is Status.EXACT:
            solution = pdef.getSolutionPath()
            path = np.array([_to_array(solution.getState(i), dim) for i in range(solution.getStateCount())])
            cost = float(solution.cost(objective).value())
            monitor.record(elapsed, cost)  # the final improvement may postdate the last poll
        elif status is Status.APPROXIMATE:
            extra["approximate_difference"] = float(pdef.getSolutionDifference())

        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        has_count = hasattr(planner, "numIterations")
        iterations = int(planner.numIterations()) if has_count else monitor.evaluations
        return PlanResult(
            success=False,  # decided by Planner.solve after the dense re-check
            status=status,
            path=path,
            first_solution_time_s=monitor.first_solution_time if status is Status.EXACT else None,
            iterations=iterations,
            tree_sizes=[int(data.numVertices())],
            progress=monitor.progress,
            cost=cost,
            extra=extra,
        )


class RRTConnect(OMPLPlanner):
    """OMPL RRTConnect. Params: ``range`` (0 = auto), ``intermediate_states``."""

    name = "ompl_rrt_connect"
    ompl_class = "RRTConnect"
    defaults = {"range": 0.0, "intermediate_states": False}
    setters = {"range": "setRange", "intermediate_states": "setIntermediateStates"}


class RRT(OMPLPlanner):
    """OMPL RRT. Params: ``range``, ``goal_bias``, ``intermediate_states``."""

    name = "ompl_rrt"
    ompl_class = "RRT"
    defaults = {"range": 0.0, "goal_bias": 0.05, "intermediate_states": False}
    setters = {
        "range": "setRange",
        "goal_bias": "setGoalBias",
        "intermediate_states": "setIntermediateStates",
    }


_RRTSTAR_COMMON_DEFAULTS: dict[str, Any] = {
    "range": 0.0,
    "goal_bias": 0.05,
    "rewire_factor": 1.1,
    "use_k_nearest": True,
    "delay_cc": True,
    "prune_threshold": 0.05,
}
_RRTSTAR_COMMON_SETTERS = {
    "range": "setRange",
    "goal_bias": "setGoalBias",
    "rewire_factor": "setRewireFactor",
    "use_k_nearest": "setKNearest",
    "delay_cc": "setDelayCC",
    "prune_threshold": "setPruneThreshold",
}


class RRTstar(OMPLPlanner):
    """OMPL RRT*. Params: ``range``, ``goal_bias``, ``rewire_factor``, ``use_k_nearest``, ``delay_cc``,
    ``prune_threshold``, ``tree_pruning``, ``informed_sampling``, ``sample_rejection``,
    ``new_state_rejection``, ``admissible_cost_to_come``, ``focus_search``."""

    name = "ompl_rrt_star"
    ompl_class = "RRTstar"
    defaults = {
        **_RRTSTAR_COMMON_DEFAULTS,
        "tree_pruning": False,
        "informed_sampling": False,
        "sample_rejection": False,
        "new_state_rejection": False,
        "admissible_cost_to_come": True,
        "focus_search": False,
    }
    setters = {
        **_RRTSTAR_COMMON_SETTERS,
        "tree_pruning": "setTreePruning",
        "informed_sampling": "setInformedSampling",
        "sample_rejection": "setSampleRejection",
        "new_state_rejection": "setNewStateRejection",
        "admissible_cost_to_come": "setAdmissibleCostToCome",
        "focus_search": "setFocusSearch",
    }


class InformedRRTstar(OMPLPlanner):
    """OMPL Informed RRT*. Params: ``range``, ``goal_bias``, ``rewire_factor``, ``use_k_nearest``,
    ``delay_cc``, ``prune_threshold``."""

    name = "ompl_informed_rrt_star"
    ompl_class = "InformedRRTstar"
    defaults = dict(_RRTSTAR_COMMON_DEFAULTS)
    setters = dict(_RRTSTAR_COMMON_SETTERS)


class SORRTstar(OMPLPlanner):
    """OMPL Sorted RRT*. Params: as :class:`InformedRRTstar` plus ``batch_size``."""

    name = "ompl_sorrt_star"
    ompl_class = "SORRTstar"
    defaults = {**_RRTSTAR_COMMON_DEFAULTS, "batch_size": 100}
    setters = {**_RRTSTAR_COMMON_SETTERS, "batch_size": "setBatchSize"}


class BITstar(OMPLPlanner):
    """OMPL BIT*. Params: ``rewire_factor``, ``samples_per_batch``, ``use_k_nearest``, ``pruning``,
    ``prune_threshold_fraction``, ``just_in_time_sampling``, ``drop_samples_on_prune``,
    ``stop_on_soln_improvement``."""

    name = "ompl_bit_star"
    ompl_class = "BITstar"
    defaults = {
        "rewire_factor": 1.1,
        "samples_per_batch": 100,
        "use_k_nearest": True,
        "pruning": True,
        "prune_threshold_fraction": 0.05,
        "just_in_time_sampling": False,
        "drop_samples_on_prune": False,
        "stop_on_soln_improvement": False,
    }
    setters = {
        "rewire_factor": "setRewireFactor",
        "samples_per_batch": "setSamplesPerBatch",
        "use_k_nearest": "setUseKNearest",
        "pruning": "setPruning",
        "prune_threshold_fraction": "setPruneThresholdFraction",
        "just_in_time_sampling": "setJustInTimeSampling",
        "drop_samples_on_prune": "setDropSamplesOnPrune",
        "stop_on_soln_improvement": "setStopOnSolnImprovement",
    }


class AORRTC(OMPLPlanner):
    """OMPL AORRTC (asymptotically optimal RRT-Connect). Params: ``range``.

    It ignores the objective's cost threshold; ``stop_at_first`` is enforced by the Python condition.
    Its ``getPlannerData`` is empty in the wheel, so ``tree_sizes`` reads ``[0]``.
    """

    name = "ompl_aorrtc"
    ompl_class = "AORRTC"
    defaults = {"range": 0.0}
    setters = {"range": "setRange"}

    def _solve(
        self,
        problem: ProblemAPI,
        budget: Budget,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        # OMPL 2.0.1's AORRTC aborts with "Zero-length path found" (reported as an invalid goal) when the
        # start and goal connect directly; that straight path is the optimum, so return it as AORRTC would.
        t0 = time.perf_counter()
        if problem.is_motion_valid(problem.start, problem.goal):
            path = np.stack([np.asarray(problem.start, float), np.asarray(problem.goal, float)])
            cost = float(problem.distance(path[0], path[1]))
            elapsed = time.perf_counter() - t0
            if progress is not None:
                progress(elapsed, cost)
            return PlanResult(
                success=True, status=Status.EXACT, path=path, first_solution_time_s=elapsed,
                progress=[(elapsed, cost)], cost=cost, tree_sizes=[0],
                extra={"ompl_planner": self.ompl_class, "direct_connection": True},
            )
        return super()._solve(problem, budget, rng, progress)


class PRM(OMPLPlanner):
    """OMPL PRM. Params: ``max_nearest_neighbors``. Ignores ``max_iterations``; not reproducible."""

    name = "ompl_prm"
    ompl_class = "PRM"
    threaded_ptc = True
    defaults = {"max_nearest_neighbors": 10}
    setters = {"max_nearest_neighbors": "setMaxNearestNeighbors"}


class PRMstar(OMPLPlanner):
    """OMPL PRM* (k* connection strategy, no tunable parameter). Ignores ``max_iterations``."""

    name = "ompl_prm_star"
    ompl_class = "PRMstar"
    threaded_ptc = True
    defaults: ClassVar[dict[str, Any]] = {}
    setters: ClassVar[dict[str, str]] = {}


_FMT_SETTERS = {
    "num_samples": "setNumSamples",
    "radius_multiplier": "setRadiusMultiplier",
    "nearest_k": "setNearestK",
    "cache_cc": "setCacheCC",
    "heuristics": "setHeuristics",
    "extended_fmt": "setExtendedFMT",
}


class FMT(OMPLPlanner):
    """OMPL FMT*. Params: ``num_samples``, ``radius_multiplier``, ``nearest_k``, ``cache_cc``, ``heuristics``,
    ``extended_fmt`` (adds samples until a solution is found)."""

    name = "ompl_fmt"
    ompl_class = "FMT"
    defaults = {
        "num_samples": 1000,
        "radius_multiplier": 1.1,
        "nearest_k": True,
        "cache_cc": True,
        "heuristics": False,
        "extended_fmt": True,
    }
    setters = _FMT_SETTERS


class BFMT(OMPLPlanner):
    """OMPL bidirectional FMT*. Params: as :class:`FMT` (OMPL's BFMT defaults differ)."""

    name = "ompl_bfmt"
    ompl_class = "BFMT"
    defaults = {
        "num_samples": 1000,
        "radius_multiplier": 1.0,
        "nearest_k": True,
        "cache_cc": True,
        "heuristics": True,
        "extended_fmt": True,
    }
    setters = _FMT_SETTERS


class KPIECE1(OMPLPlanner):
    """OMPL KPIECE1 (default projection of the space). Params: ``range``, ``goal_bias``,
    ``border_fraction``, ``failed_expansion_score_factor``, ``min_valid_path_fraction``."""

    name = "ompl_kpiece1"
    ompl_class = "KPIECE1"
    defaults = {
        "range": 0.0,
        "goal_bias": 0.05,
        "border_fraction": 0.9,
        "failed_expansion_score_factor": 0.5,
        "min_valid_path_fraction": 0.2,
    }
    setters = {
        "range": "setRange",
        "goal_bias": "setGoalBias",
        "border_fraction": "setBorderFraction",
        "failed_expansion_score_factor": "setFailedExpansionCellScoreFactor",
        "min_valid_path_fraction": "setMinValidPathFraction",
    }


class BKPIECE1(OMPLPlanner):
    """OMPL BKPIECE1. Params: ``range``, ``border_fraction``, ``failed_expansion_score_factor``,
    ``min_valid_path_fraction``."""

    name = "ompl_bkpiece1"
    ompl_class = "BKPIECE1"
    defaults = {
        "range": 0.0,
        "border_fraction": 0.9,
        "failed_expansion_score_factor": 0.5,
        "min_valid_path_fraction": 0.5,
    }
    setters = {
        "range": "setRange",
        "border_fraction": "setBorderFraction",
        "failed_expansion_score_factor": "setFailedExpansionCellScoreFactor",
        "min_valid_path_fraction": "setMinValidPathFraction",
    }


class LBKPIECE1(OMPLPlanner):
    """OMPL lazy BKPIECE1. Params: ``range``, ``border_fraction``, ``min_valid_path_fraction``."""

    name = "ompl_lbkpiece1"
    ompl_class = "LBKPIECE1"
    defaults = {"range": 0.0, "border_fraction": 0.9, "min_valid_path_fraction": 0.5}
    setters = {
        "range": "setRange",
        "border_fraction": "setBorderFraction",
        "min_valid_path_fraction": "setMinValidPathFraction",
    }


#: Registry name → plugin class (the entry points in pyproject.toml point at the same classes).
OMPL_PLANNERS: dict[str, type[OMPLPlanner]] = {
    cls.name: cls
    for cls in (
        RRTConnect,
        RRT,
        RRTstar,
        InformedRRTstar,
        SORRTstar,
        BITstar,
        AORRTC,
        PRM,
        PRMstar,
        FMT,
        BFMT,
        KPIECE1,
        BKPIECE1,
        LBKPIECE1,
    )
}
