"""OMPL geometric planners (the ``ompl`` 2.0.1 PyPI wheel, nanobind bindings) as towerbench plugins.

One base class, :class:`OMPLPlanner`, builds the OMPL problem from a
:class:`~towerbench.problem_api.ProblemAPI` through :mod:`towerbench.planners.ompl_bridge` (space,
validity checkers, termination from the search's deadline, seeding: documented there) and maps the result
back; each subclass only names the OMPL class and its parameters (with their types and ranges).

Results: OMPL's exact waypoints are returned unchanged (the base class re-checks them densely); an
approximate solution is a failure (``Status.APPROXIMATE``), an OMPL "infeasible" is ``Status.NO_PATH``.
``ParamSet`` is not bound in the wheel (``planner.params()`` fails to convert), so parameters go through
the typed setters.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import ompl.base as ob
import ompl.geometric as og
from towerbench.planners.common.rrt_star_connect_core import auto_step
from towerbench.planners.ompl_bridge import (
    STATUS_MAP,
    Monitor,
    seed_ompl,
    set_ompl_log_level,
    setup_problem,
    termination,
    to_array,
)

from towerbench.planner import Deadline, Param, Planner, PlanResult, Status
from towerbench.problem_api import SPACES, ProblemAPI
from towerbench.types import FloatArray, ProgressCallback

__all__ = ["OMPL_PLANNERS", "OMPLPlanner", "seed_ompl", "set_ompl_log_level"]

# parameter specs shared by several planners (OMPL's own ranges where its setters check one)
_RANGE = Param(
    float,
    low=0.0,
    nullable=True,
    doc="max extension per step; null = the own planners' step (5 % of the bounds' diagonal); 0 = OMPL auto "
    "(0.2 x the maximum extent)",
)
_GOAL_BIAS = Param(float, low=0.0, high=1.0, doc="probability of sampling the goal")
_FRACTION = Param(float, low=0.0, high=1.0, doc="a fraction in [0, 1]")
_OPEN_FRACTION = Param(float, low=0.0, high=1.0, low_inclusive=False, doc="a fraction in (0, 1]")
_POSITIVE = Param(float, low=0.0, low_inclusive=False, doc="a positive factor")
_COUNT = Param(int, low=1, doc="a positive count")
_FLAG = Param(bool, doc="a switch")


class OMPLPlanner(Planner):
    """Base class of the OMPL plugins: subclasses set :attr:`ompl_class`, :attr:`defaults`, :attr:`setters`
    and :attr:`params_spec`.

    Parameters (``defaults``) are OMPL's own defaults, except ``range``: ``None`` (the default) is the own
    planners' steering step, 5 % of the bounds' diagonal
    (:func:`~towerbench.planners.common.rrt_star_connect_core.auto_step`), so every planner steers by the same
    distance; ``range = 0`` is OMPL's automatic range (0.2 × the space's maximum extent). For the other
    parameters a ``None`` value leaves OMPL's default untouched.
    """

    #: Every planning space: the bridge builds a real-vector space of the problem's dimension and bounds.
    spaces: ClassVar[tuple[str, ...]] = SPACES
    #: Name of the class in ``ompl.geometric``.
    ompl_class: ClassVar[str] = ""
    #: OMPL's RNG is seeded once per process (the wheel ignores later seeds): one fresh process per trial.
    isolate_trials: ClassVar[bool] = True
    #: towerbench parameter name → OMPL setter method.
    setters: ClassVar[dict[str, str]] = {}
    #: Planner evaluates the termination condition from a second thread (no Python condition allowed).
    threaded_ptc: ClassVar[bool] = False

    def resolved_params(self, problem: ProblemAPI) -> dict[str, Any]:
        """The parameters handed to OMPL: ``range = None`` becomes the own planners' step for ``problem``."""
        params = dict(self.params)
        if "range" in params and params["range"] is None:
            params["range"] = auto_step(problem, None)
        return params

    def _make_ompl_planner(self, si: ob.SpaceInformation, params: dict[str, Any] | None = None) -> Any:
        # the values were validated in __init__: an AORRTC destroyed before setup() segfaults in this wheel
        planner = getattr(og, self.ompl_class)(si)
        for key, value in (self.params if params is None else params).items():
            if value is not None:
                getattr(planner, self.setters[key])(value)
        return planner

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        budget = deadline.budget
        # seed before any OMPL object exists: spaces and planners may create samplers/RNGs
        seed = int(rng.integers(1, 2**31 - 1))
        seeded = seed_ompl(seed)
        dim = int(problem.dim)
        setup = setup_problem(problem, budget.stop_at_first)
        pdef, guard = setup.pdef, setup.guard

        params = self.resolved_params(problem)
        planner = self._make_ompl_planner(setup.si, params)
        planner.setProblemDefinition(pdef)
        planner.setup()
        monitor = Monitor(planner, pdef, deadline, guard, progress)
        label = f"{type(self).__name__}: OMPL's {self.ompl_class}"
        ptc = termination(label, pdef, deadline, monitor, self.threaded_ptc)
        ompl_status = planner.solve(ptc)
        elapsed = deadline.elapsed()
        if guard.error is not None:
            raise guard.error

        status = STATUS_MAP.get(ompl_status.getStatus(), Status.CRASH)
        if status is Status.EXACT and not pdef.hasExactSolution():
            status = Status.APPROXIMATE
        path: FloatArray | None = None
        cost: float | None = None
        extra: dict[str, Any] = {
            "ompl_planner": self.ompl_class,
            "ompl_params": params,
            "ompl_status": ompl_status.asString(),
            "ompl_seed": seed,
            "ompl_seeded": seeded,
            "longest_valid_segment": float(setup.space.getLongestValidSegmentLength()),
            "ptc_evaluations": monitor.evaluations,
        }
        if status is Status.EXACT:
            solution = pdef.getSolutionPath()
            path = np.array([to_array(solution.getState(i), dim) for i in range(solution.getStateCount())])
            cost = float(solution.cost(setup.objective).value())
            monitor.record(elapsed, cost)  # the final improvement may postdate the last poll
        elif status is Status.APPROXIMATE:
            extra["approximate_difference"] = float(pdef.getSolutionDifference())

        data = ob.PlannerData(setup.si)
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
    defaults = {"range": None, "intermediate_states": False}
    setters = {"range": "setRange", "intermediate_states": "setIntermediateStates"}
    params_spec = {"range": _RANGE, "intermediate_states": _FLAG}


class RRT(OMPLPlanner):
    """OMPL RRT. Params: ``range``, ``goal_bias``, ``intermediate_states``."""

    name = "ompl_rrt"
    ompl_class = "RRT"
    defaults = {"range": None, "goal_bias": 0.05, "intermediate_states": False}
    setters = {
        "range": "setRange",
        "goal_bias": "setGoalBias",
        "intermediate_states": "setIntermediateStates",
    }
    params_spec = {"range": _RANGE, "goal_bias": _GOAL_BIAS, "intermediate_states": _FLAG}


_RRTSTAR_COMMON_DEFAULTS: dict[str, Any] = {
    "range": None,
    "goal_bias": 0.05,
    "rewire_factor": 1.1,
    "use_k_nearest": True,
    "delay_cc": True,
    "prune_threshold": 0.05,
}
_RRTSTAR_COMMON_SPEC: dict[str, Param] = {
    "range": _RANGE,
    "goal_bias": _GOAL_BIAS,
    "rewire_factor": Param(float, low=0.0, low_inclusive=False, doc="multiplies the RRT* rewiring radius / k"),
    "use_k_nearest": _FLAG,
    "delay_cc": _FLAG,
    "prune_threshold": Param(float, low=0.0, high=1.0, doc="relative cost drop that triggers tree pruning"),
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
    params_spec = {
        **_RRTSTAR_COMMON_SPEC,
        **dict.fromkeys(
            (
                "tree_pruning",
                "informed_sampling",
                "sample_rejection",
                "new_state_rejection",
                "admissible_cost_to_come",
                "focus_search",
            ),
            _FLAG,
        ),
    }


class InformedRRTstar(OMPLPlanner):
    """OMPL Informed RRT*. Params: ``range``, ``goal_bias``, ``rewire_factor``, ``use_k_nearest``,
    ``delay_cc``, ``prune_threshold``."""

    name = "ompl_informed_rrt_star"
    ompl_class = "InformedRRTstar"
    defaults = dict(_RRTSTAR_COMMON_DEFAULTS)
    setters = dict(_RRTSTAR_COMMON_SETTERS)
    params_spec = dict(_RRTSTAR_COMMON_SPEC)


class SORRTstar(OMPLPlanner):
    """OMPL Sorted RRT*. Params: as :class:`InformedRRTstar` plus ``batch_size``."""

    name = "ompl_sorrt_star"
    ompl_class = "SORRTstar"
    defaults = {**_RRTSTAR_COMMON_DEFAULTS, "batch_size": 100}
    setters = {**_RRTSTAR_COMMON_SETTERS, "batch_size": "setBatchSize"}
    params_spec = {**_RRTSTAR_COMMON_SPEC, "batch_size": _COUNT}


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
    params_spec = {
        "rewire_factor": _POSITIVE,
        "samples_per_batch": _COUNT,
        "use_k_nearest": _FLAG,
        "pruning": _FLAG,
        "prune_threshold_fraction": _FRACTION,
        "just_in_time_sampling": _FLAG,
        "drop_samples_on_prune": _FLAG,
        "stop_on_soln_improvement": _FLAG,
    }


class AORRTC(OMPLPlanner):
    """OMPL AORRTC (asymptotically optimal RRT-Connect). Params: ``range``.

    It ignores the objective's cost threshold; ``stop_at_first`` is enforced by the Python condition.
    Its ``getPlannerData`` is empty in the wheel, so ``tree_sizes`` reads ``[0]``.
    """

    name = "ompl_aorrtc"
    ompl_class = "AORRTC"
    defaults = {"range": None}
    setters = {"range": "setRange"}
    params_spec = {"range": _RANGE}

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        # OMPL 2.0.1's AORRTC aborts with "Zero-length path found" (reported as an invalid goal) when the
        # start and goal connect directly; that straight path is the optimum, so return it as AORRTC would.
        if problem.is_motion_valid(problem.start, problem.goal):
            path = np.stack([np.asarray(problem.start, float), np.asarray(problem.goal, float)])
            cost = float(problem.distance(path[0], path[1]))
            elapsed = deadline.elapsed()
            if progress is not None:
                progress(elapsed, cost)
            return PlanResult(
                success=True,
                status=Status.EXACT,
                path=path,
                first_solution_time_s=elapsed,
                progress=[(elapsed, cost)],
                cost=cost,
                tree_sizes=[0],
                extra={"ompl_planner": self.ompl_class, "direct_connection": True},
            )
        return super()._solve(problem, deadline, rng, progress)


class PRM(OMPLPlanner):
    """OMPL PRM. Params: ``max_nearest_neighbors`` (roadmap neighbours tried per new milestone).

    Ignores ``max_iterations`` (OMPL checks termination from a second thread), so it is not
    bit-reproducible.
    """

    name = "ompl_prm"
    ompl_class = "PRM"
    threaded_ptc = True
    defaults = {"max_nearest_neighbors": 10}
    setters = {"max_nearest_neighbors": "setMaxNearestNeighbors"}
    params_spec = {"max_nearest_neighbors": _COUNT}


class PRMstar(OMPLPlanner):
    """OMPL PRM* (OMPL's k* connection strategy: no parameter to tune).

    Ignores ``max_iterations`` (termination is checked from a second thread, as in :class:`PRM`).
    """

    name = "ompl_prm_star"
    ompl_class = "PRMstar"
    threaded_ptc = True
    defaults: ClassVar[dict[str, Any]] = {}
    setters: ClassVar[dict[str, str]] = {}
    params_spec: ClassVar[dict[str, Param]] = {}


_FMT_SPEC: dict[str, Param] = {
    "num_samples": _COUNT,
    "radius_multiplier": _POSITIVE,
    "nearest_k": _FLAG,
    "cache_cc": _FLAG,
    "heuristics": _FLAG,
    "extended_fmt": _FLAG,
}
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
    params_spec = _FMT_SPEC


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
    params_spec = _FMT_SPEC


class KPIECE1(OMPLPlanner):
    """OMPL KPIECE1 (default projection of the space). Params: ``range``, ``goal_bias``,
    ``border_fraction``, ``failed_expansion_score_factor``, ``min_valid_path_fraction``."""

    name = "ompl_kpiece1"
    ompl_class = "KPIECE1"
    defaults = {
        "range": None,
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
    params_spec = {
        "range": _RANGE,
        "goal_bias": _GOAL_BIAS,
        "border_fraction": _OPEN_FRACTION,
        "failed_expansion_score_factor": _OPEN_FRACTION,
        "min_valid_path_fraction": _FRACTION,
    }


class BKPIECE1(OMPLPlanner):
    """OMPL BKPIECE1. Params: ``range``, ``border_fraction``, ``failed_expansion_score_factor``,
    ``min_valid_path_fraction``."""

    name = "ompl_bkpiece1"
    ompl_class = "BKPIECE1"
    defaults = {
        "range": None,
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
    params_spec = {
        "range": _RANGE,
        "border_fraction": _OPEN_FRACTION,
        "failed_expansion_score_factor": _OPEN_FRACTION,
        "min_valid_path_fraction": _FRACTION,
    }


class LBKPIECE1(OMPLPlanner):
    """OMPL lazy BKPIECE1. Params: ``range``, ``border_fraction``, ``min_valid_path_fraction``."""

    name = "ompl_lbkpiece1"
    ompl_class = "LBKPIECE1"
    defaults = {"range": None, "border_fraction": 0.9, "min_valid_path_fraction": 0.5}
    setters = {
        "range": "setRange",
        "border_fraction": "setBorderFraction",
        "min_valid_path_fraction": "setMinValidPathFraction",
    }
    params_spec = {"range": _RANGE, "border_fraction": _OPEN_FRACTION, "min_valid_path_fraction": _FRACTION}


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
