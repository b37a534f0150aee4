"""The trial engine: one seed derivation, one timed planner call, one place that counts checks.

Everything that runs trials — ``towerbench run`` (:mod:`towerbench.bench.runner`), ``towerbench perf`` and the
learned sampler's training and evaluation — goes through :func:`run_trial`, so a trial is timed, counted,
seeded and caught the same way wherever it runs:

* :func:`trial_seed` is the only seed derivation: ``SeedSequence([seed, region, query, run])`` gives both the
  recorded 63-bit integer and the Generator, so a trial's random stream depends on nothing else (not on which
  trials ran before it in the process).
* :func:`run_trial` calls ``planner.solve`` under the :class:`~towerbench.planner.Budget` (planners turn it into
  their deadline), times the call, counts the problem's configuration and motion checks around it and turns a
  crashing plugin into a ``crash`` outcome instead of the end of a sweep.
* :func:`warm_up` compiles (or loads from numba's cache) every compiled kernel before the first timed trial of a
  process, so compile time is never charged to a trial.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from towerbench.errors import TowerbenchError
from towerbench.planner import Budget, Planner, PlanResult, Status
from towerbench.problem_api import ProblemAPI

log = logging.getLogger(__name__)

_warmed = False


def trial_seed(seed: int, region: int, query: int, run: int) -> tuple[int, np.random.Generator]:
    """Integer seed (63-bit, fits SQLite) and Generator of one trial, both from the same SeedSequence."""
    ss = np.random.SeedSequence([int(seed), int(region), int(query), int(run)])
    as_int = int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    return as_int, np.random.default_rng(ss)


def warm_up() -> float:
    """Compile every numba kernel the planners reach (once per process); returns the seconds it took.

    Numba's on-disk cache makes a warm process cheap; a cold cache (a fresh clone, a new
    ``NUMBA_CACHE_DIR``) pays compilation here, before any clock starts.
    """
    global _warmed
    if _warmed:
        return 0.0
    t0 = time.perf_counter()
    from towerbench.kernels import warm_up as warm_kernels

    warm_kernels()
    _warmed = True
    elapsed = time.perf_counter() - t0
    log.debug("compiled kernels warmed in %.2f s", elapsed)
    return elapsed


@dataclass
class TrialOutcome:
    """What the engine measured around one planner call.

    Attributes:
        status: The planner status (``crash`` when the planner raised).
        success: An exact path that passed the dense re-check.
        result: The planner's result (None after a crash).
        time_s: Wall-clock seconds of the call, measured here.
        collision_checks: Configuration checks the call made (the problem's counter).
        motion_checks: Motion checks the call made.
        disagreements: Fast-vs-exact checker disagreements during the call (0 where not counted).
        progress: ``(time_s, best_cost)`` improvements (the result's, else those reported live).
        error: ``"Type: message"`` of a crash, else None.
    """

    status: str
    success: bool
    result: PlanResult | None
    time_s: float
    collision_checks: int
    motion_checks: int
    disagreements: int
    progress: list[list[float]] = field(default_factory=list)
    error: str | None = None


def _counter(problem: ProblemAPI, name: str) -> int:
    return int(getattr(problem, name, 0) or 0)


def run_trial(planner: Planner, problem: ProblemAPI, budget: Budget, rng: np.random.Generator) -> TrialOutcome:
    """Run one planner call and measure it.

    Args:
        planner: A configured planner instance.
        problem: A fresh problem (its counters are differenced, so it may be shared).
        budget: The trial's budget.
        rng: The trial's Generator (from :func:`trial_seed`).

    Raises:
        TowerbenchError: A configuration problem raised by the planner (the job stops; a crash of any other
            kind is an outcome).
    """
    live: list[list[float]] = []
    checks0, motions0 = _counter(problem, "n_config_checks"), _counter(problem, "n_motion_checks")
    disagree0 = _counter(problem, "n_disagreements")
    t0 = time.perf_counter()
    try:
        result = planner.solve(problem, budget, rng, progress=lambda t, c: live.append([float(t), float(c)]))
    except TowerbenchError:
        raise
    except Exception as err:  # a crashing plugin is a result, not the end of the sweep
        log.warning(
            "planner %s crashed: %s: %s",
            planner.name,
            type(err).__name__,
            err,
            exc_info=log.isEnabledFor(logging.DEBUG),
        )
        return TrialOutcome(
            status=Status.CRASH.value,
            success=False,
            result=None,
            time_s=time.perf_counter() - t0,
            collision_checks=_counter(problem, "n_config_checks") - checks0,
            motion_checks=_counter(problem, "n_motion_checks") - motions0,
            disagreements=_counter(problem, "n_disagreements") - disagree0,
            progress=live,
            error=f"{type(err).__name__}: {err}",
        )
    progress = [[float(t), float(c)] for t, c in result.progress] if result.progress else live
    return TrialOutcome(
        status=Status(result.status).value,
        success=bool(result.success),
        result=result,
        time_s=float(result.time_s),
        collision_checks=_counter(problem, "n_config_checks") - checks0,
        motion_checks=_counter(problem, "n_motion_checks") - motions0,
        disagreements=_counter(problem, "n_disagreements") - disagree0,
        progress=progress,
    )


def outcome_fields(outcome: TrialOutcome) -> dict[str, Any]:
    """The record fields of an outcome (results.jsonl names)."""
    res = outcome.result
    return {
        "success": outcome.success,
        "status": outcome.status,
        "time_s": outcome.time_s,
        "first_solution_time_s": None if res is None else res.first_solution_time_s,
        "collision_checks": outcome.collision_checks,
        "motion_checks": outcome.motion_checks,
        "iterations": 0 if res is None else int(res.iterations),
        "tree_sizes": [] if res is None else [int(n) for n in res.tree_sizes],
        "progress": outcome.progress,
        "planner_cost": None if res is None else res.cost,
        "checker_disagreements": outcome.disagreements,
        "error": outcome.error,
    }
