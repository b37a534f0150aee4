"""The trial engine: one seed derivation, one timed planner call, one place that counts checks.

Everything that runs trials — ``towerbench run`` (:mod:`towerbench.experiment.runner`), ``towerbench perf`` and the
learned sampler's training and evaluation — goes through :func:`run_trial`, so a trial is timed, counted,
seeded and caught the same way wherever it runs:

* :func:`trial_seed` is the only seed derivation: ``SeedSequence([seed, region, query, run])`` gives both the
  recorded 63-bit integer and the Generator, so a trial's random stream depends on nothing else (not on which
  trials ran before it in the process).
* :func:`run_trial` calls ``planner.solve`` under the :class:`~towerbench.planner.Budget` (planners turn it into
  their deadline), times the call, takes the configuration and motion checks ``Planner.solve`` counted (or
  counts them around a crashed call, which returns no result) and turns a crashing plugin into a ``crash``
  outcome instead of the end of a sweep.
* :func:`warm_up` compiles (or loads from numba's cache) every compiled kernel before the first timed trial of a
  process, so compile time is never charged to a trial.
* :func:`in_fresh_process` runs a trial in a forked copy of the process, for planners whose process-global
  random state a seed cannot reset (``Planner.isolate_trials``: OMPL seeds its RNG once per process), so such a
  trial's result does not depend on the trials that ran before it.

* :func:`run_trials` is the one producer loop (OMPL's ``Benchmark::benchmark``): planners × problems × runs,
  each trial seeded by :func:`trial_seed`, run under its budget through :func:`run_trial`, isolated in a
  fresh process where the planner asks for it, and handed back with whatever the caller asked to collect
  from the trial's problem (computed in the process that ran it). ``towerbench run``'s runner, the studies,
  the screening oracles, the twin's searches and figures and the learned sampler's loops all call it.
"""

from __future__ import annotations

import logging
import os
import pickle
import resource
import signal
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from towerbench.errors import InvalidStateError, TowerbenchError
from towerbench.planner import Budget, Planner, PlanResult, Status, problem_checks
from towerbench.problem_api import ProblemAPI

log = logging.getLogger(__name__)

#: The pid of the running :func:`in_fresh_process` child (signals are forwarded to it), else None.
_child: list[int | None] = [None]

T = TypeVar("T")


def trial_seed(seed: int, region: int, query: int, run: int) -> tuple[int, np.random.Generator]:
    """Integer seed (63-bit, fits SQLite) and Generator of one trial, both from the same SeedSequence."""
    ss = np.random.SeedSequence([int(seed), int(region), int(query), int(run)])
    as_int = int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    return as_int, np.random.default_rng(ss)


def warm_up() -> float:
    """Compile (or load from numba's cache) every kernel the planners reach; returns the seconds it took.

    :func:`towerbench.kernels.warm_up`, imported lazily so a toy-problem job never loads numba. A cold cache
    (a fresh clone, a new ``NUMBA_CACHE_DIR``) pays compilation here, before any clock starts; a second call
    in a process costs milliseconds.
    """
    from towerbench.kernels import warm_up as warm_kernels

    return warm_kernels()


@dataclass
class TrialOutcome:
    """What the engine measured around one planner call.

    Attributes:
        status: The planner status (``crash`` when the planner raised).
        success: An exact path that passed the dense re-check (the record's ``geometric_success``).
        result: The planner's result (None after a crash).
        time_s: Wall-clock seconds of the call, measured here.
        collision_checks: Configuration checks the call made (the result's ``collision_checks``).
        motion_checks: Motion checks the call made (the result's ``motion_checks``).
        disagreements: Fast-vs-exact checker disagreements during the call (0 where not counted).
        progress: ``(time_s, best_cost)`` improvements (the result's, else those reported live).
        error: ``"Type: message"`` of a crash, else None.
        memory_mb: Peak resident-memory increase over the call (MiB; see :func:`_memory_mark`).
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
    memory_mb: float | None = None


def _status_kb(field_name: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith(field_name + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def _memory_mark() -> tuple[str, int]:
    """Start a peak-RSS measurement: reset the kernel's high-water mark (VmHWM) to the current RSS.

    Writing ``5`` to ``/proc/self/clear_refs`` resets VmHWM (Linux >= 4.0), so VmHWM after the call is the
    call's own peak. Where that is not possible the process-lifetime ``ru_maxrss`` is used, which only shows
    an increase when the trial sets a new process peak (a lower bound).
    """
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
        rss = _status_kb("VmRSS")
        if rss is not None:
            return "hwm", rss
    except OSError:
        pass
    return "maxrss", int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _memory_mb(mark: tuple[str, int]) -> float:
    """Peak resident-memory increase (MiB, OMPL's "MB") since :func:`_memory_mark`; never negative."""
    kind, before = mark
    peak = _status_kb("VmHWM") if kind == "hwm" else None
    if peak is None:
        peak = int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # kB on Linux
    return max(0.0, (peak - before) / 1024.0)


def run_trial(planner: Planner, problem: ProblemAPI, budget: Budget, rng: np.random.Generator) -> TrialOutcome:
    """Run one planner call and measure it.

    Args:
        planner: A configured planner instance.
        problem: A fresh problem or a shared one (``Planner.solve`` differences its counters).
        budget: The trial's budget.
        rng: The trial's Generator (from :func:`trial_seed`).

    Raises:
        TowerbenchError: A configuration problem raised by the planner (the job stops; a crash of any other
            kind is an outcome).
    """
    live: list[list[float]] = []
    checks0 = problem_checks(problem)  # only for a crash, which returns no result to read them from
    mark = _memory_mark()  # before the clock starts: the reset is not charged to the trial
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
        collision, motion, disagree = (n - n0 for n, n0 in zip(problem_checks(problem), checks0, strict=True))
        return TrialOutcome(
            status=Status.CRASH.value,
            success=False,
            result=None,
            time_s=time.perf_counter() - t0,
            collision_checks=collision,
            motion_checks=motion,
            disagreements=disagree,
            progress=live,
            error=f"{type(err).__name__}: {err}",
            memory_mb=_memory_mb(mark),
        )
    progress = [[float(t), float(c)] for t, c in result.progress] if result.progress else live
    return TrialOutcome(
        status=Status(result.status).value,
        success=bool(result.success),
        result=result,
        time_s=float(result.time_s),
        collision_checks=int(result.collision_checks),
        motion_checks=int(result.motion_checks),
        disagreements=int(result.disagreements),
        progress=progress,
        memory_mb=_memory_mb(mark),
    )


def outcome_fields(outcome: TrialOutcome) -> dict[str, Any]:
    """The record fields of an outcome (results.jsonl names; its geometric ``success`` is ``geometric_success``)."""
    res = outcome.result
    return {
        "geometric_success": outcome.success,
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
        "memory_mb": outcome.memory_mb,
    }


def can_fork() -> bool:
    """Whether :func:`in_fresh_process` is available (POSIX ``fork``)."""
    return hasattr(os, "fork")


def forward_signal(signum: int) -> None:
    """Pass a signal on to the running fresh-process trial, if any (its own handler cancels its deadline)."""
    pid = _child[0]
    if pid is not None:
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass


def in_fresh_process(fn: Callable[[], T]) -> T:
    """Run ``fn()`` in a forked child and return its (pickled) result; its exception is re-raised here.

    The child is a copy of this process as it is now (world built, kernels compiled) and leaves through
    ``os._exit``, so it never runs this process's ``finally`` blocks, flushes its buffers or closes its files.

    Raises:
        RuntimeError: The child died without a result (e.g. killed by a signal).
    """
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        code = 0
        try:
            os.close(read_fd)
            try:
                payload = pickle.dumps((True, fn()))
            except BaseException as err:  # noqa: BLE001 - carried to the parent, which re-raises it
                try:
                    payload = pickle.dumps((False, err))
                except Exception:
                    payload = pickle.dumps((False, RuntimeError(f"{type(err).__name__}: {err}")))
            with os.fdopen(write_fd, "wb") as fh:
                fh.write(payload)
        except BaseException:  # noqa: BLE001 - never return into the parent's code
            code = 1
        finally:
            os._exit(code)
    os.close(write_fd)
    _child[0] = pid
    try:
        with os.fdopen(read_fd, "rb") as fh:
            data = fh.read()
    finally:
        _, status = os.waitpid(pid, 0)
        _child[0] = None
    if not data:
        how = f"signal {signal.Signals(os.WTERMSIG(status)).name}" if os.WIFSIGNALED(status) else f"status {status}"
        raise RuntimeError(f"the trial's process died without a result ({how})")
    ok, value = pickle.loads(data)
    if not ok:
        raise value
    return value


#: What a caller of :func:`run_trials` asks for from each trial: called with the trial's problem and outcome
#: in the process that ran it (so it may read the problem's world), its value must pickle.
Collect = Callable[[ProblemAPI, "TrialOutcome"], Any]
C = TypeVar("C")


@dataclass(frozen=True)
class TrialKey:
    """Which trial: a planner label, a query (index or id: it enters the seed) and a run."""

    planner: str
    query: int
    run: int


@dataclass
class Trial(Generic[C]):
    """One trial of :func:`run_trials`.

    Attributes:
        key: Planner label, query and run.
        seed: The recorded 63-bit trial seed (:func:`trial_seed`).
        outcome: What the engine measured (``status`` is the invalid-state status when the problem could not
            be built).
        collected: The caller's :data:`Collect` value (None without one, or when the problem could not be built).
        problem: The trial's problem, when it ran in this process (None after an isolated trial or an invalid
            state).
    """

    key: TrialKey
    seed: int
    outcome: TrialOutcome
    collected: C | None = None
    problem: ProblemAPI | None = None


def _invalid_outcome(err: InvalidStateError) -> TrialOutcome:
    return TrialOutcome(
        status=err.status,
        success=False,
        result=None,
        time_s=0.0,
        collision_checks=0,
        motion_checks=0,
        disagreements=0,
        error=str(err),
    )


def _shippable(outcome: TrialOutcome) -> TrialOutcome:
    """The outcome with its result's unpicklable diagnostics left behind (it leaves a fresh process)."""
    res = outcome.result
    if res is not None:
        try:
            pickle.dumps(res.extra)
        except Exception:
            res.extra = {k: v for k, v in res.extra.items() if _pickles(v)}
    return outcome


def _pickles(value: Any) -> bool:
    try:
        pickle.dumps(value)
    except Exception:
        return False
    return True


def _one_trial(
    planner: Planner,
    problem_of: Callable[[], ProblemAPI],
    budget: Budget,
    rng: np.random.Generator,
    collect: Collect | None,
) -> tuple[TrialOutcome, Any, ProblemAPI | None]:
    try:
        problem = problem_of()
    except InvalidStateError as err:
        return _invalid_outcome(err), None, None
    outcome = run_trial(planner, problem, budget, rng)
    return outcome, None if collect is None else collect(problem, outcome), problem


def _isolated_trial(
    planner: Planner,
    problem_of: Callable[[], ProblemAPI],
    budget: Budget,
    rng: np.random.Generator,
    collect: Collect | None,
) -> tuple[TrialOutcome, Any]:
    outcome, collected, _ = _one_trial(planner, problem_of, budget, rng, collect)
    return _shippable(outcome), collected


def run_trials(
    planners: Mapping[str, Callable[[], Planner]],
    problems: Mapping[int, Callable[[], ProblemAPI]],
    runs: int | Sequence[int],
    *,
    budget: Budget | Mapping[str, Budget],
    seed: int,
    region: int,
    collect: Collect | None = None,
    skip: Callable[[TrialKey], bool] | None = None,
    before: Callable[[TrialKey], None] | None = None,
    isolate: bool | None = None,
) -> Iterator[Trial[Any]]:
    """Run planners × problems × runs, one trial at a time, query by query (interleaved: every planner of a
    query and run sees the same machine state).

    Args:
        planners: Label → a factory of a fresh, configured planner (one instance per trial, so no state
            carries over between trials).
        problems: Query (index or id; it enters the seed) → a factory of the trial's problem. A factory may
            return the same problem every time: its counters are differenced. An :class:`InvalidStateError`
            it raises becomes the trial's outcome.
        runs: Number of runs (0..n-1) or the run numbers.
        budget: The budget of every trial, or one per planner label.
        seed: The base seed (:func:`trial_seed` derives each trial's stream from it, the region, the query
            and the run, and from nothing else).
        region: The region id (part of the seed).
        collect: Called with ``(problem, outcome)`` in the process that ran the trial; its value comes back
            as :attr:`Trial.collected`.
        skip: Trials for which it returns True are not run (resume).
        before: Called right before each trial runs (a start time, a stop check that may raise).
        isolate: Run each trial in a fresh forked process: None (default) for the planners that ask for it
            (``Planner.isolate_trials``, e.g. OMPL's process-global RNG), True or False for all.

    Yields:
        One :class:`Trial` per trial run, in order query → run → planner.

    Raises:
        TowerbenchError: A configuration problem raised by a planner (a crash of any other kind is an outcome).
    """
    run_ids = list(range(int(runs))) if isinstance(runs, int) else [int(r) for r in runs]
    for query, problem_of in problems.items():
        for run in run_ids:
            for label, make in planners.items():
                key = TrialKey(label, int(query), run)
                if skip is not None and skip(key):
                    continue
                if before is not None:
                    before(key)
                seed_int, rng = trial_seed(seed, region, int(query), run)
                planner = make()
                b = budget if isinstance(budget, Budget) else budget[label]
                fresh = planner.isolate_trials if isolate is None else isolate
                if fresh and can_fork():
                    outcome, collected = in_fresh_process(
                        lambda: _isolated_trial(planner, problem_of, b, rng, collect)  # noqa: B023 - called now
                    )
                    yield Trial(key, seed_int, outcome, collected, None)
                else:
                    outcome, collected, problem = _one_trial(planner, problem_of, b, rng, collect)
                    yield Trial(key, seed_int, outcome, collected, problem)


def fixed(value: T) -> Callable[[], T]:
    """A factory that returns ``value`` (a problem shared by every trial, or a planner instance reused)."""
    return lambda: value


def problems_of(items: Iterable[tuple[int, ProblemAPI]]) -> dict[int, Callable[[], ProblemAPI]]:
    """``{query: factory}`` of already-built problems (each shared by its trials)."""
    return {int(q): fixed(p) for q, p in items}
