"""One job of ``towerbench run``: the plan of trials, resume by trial identity, the files of the run directory.

One job = one planner setting × one region × one space over a list of queries × ``runs`` repeats. Each trial
runs through the trial engine (:mod:`towerbench.experiment.trial`: seeds, timing, counting); this module decides
which trials still have to run and where their results go:

* **Identity and resume.** Every trial's record carries ``trial_id``, a hash of everything that changes its
  outcome (:func:`towerbench.experiment.results.trial_identity`: resolved planner parameters, query content,
  budget, margin, backend, seed, run, code commit, …). A rerun into the same directory skips exactly the
  trials whose identity is already there; a changed setting runs its trials anew.
* **One writer.** The run directory is locked (``.towerbench.lock``) while a job writes it; a second run into
  it fails at once.
* **Nothing written is lost.** Results are flushed per trial; each attempt records into its own MCAP file
  (``trials.mcap``, ``trials.1.mcap``, …; finished in ``finally``); the summary and OMPL log are replaced
  atomically; SIGTERM ends the job like Ctrl-C: the running trial is cancelled at its next deadline poll and not
  recorded, the recording is finished and the world's temp dir removed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import errno
import functools
import json
import logging
import math
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import __version__
from towerbench.errors import ConfigError, OutputError, QueryError, TowerbenchError
from towerbench.experiment import ompl_log
from towerbench.experiment.config import RunSpec
from towerbench.experiment.problems import (
    EXECUTION_FIELDS,
    METRIC_FIELDS,
    ProblemFactory,
    ProblemSource,
    resolve_factory,
)
from towerbench.experiment.progress import TrialProgress
from towerbench.experiment.results import (
    RESULTS_NAME,
    ResultsWriter,
    done_identities,
    host_info,
    iter_records,
    record_identity,
    trial_identity,
    versions,
    write_atomic,
)
from towerbench.experiment.summary import INVALID_STATUSES, format_summary, summarize
from towerbench.experiment.trial import (
    Trial,
    TrialKey,
    TrialOutcome,
    forward_signal,
    outcome_fields,
    run_trials,
    trial_seed,
)
from towerbench.planner import Budget, Planner, clear_cancel, get_planner_class, planner_distribution, request_cancel
from towerbench.problem_api import ProblemAPI
from towerbench.provenance import code_revision

__all__ = ["RECORDING_NAME", "SUMMARY_NAME", "OMPL_LOG_DIR", "TrialRunner", "format_summary", "summarize"]

log = logging.getLogger(__name__)

#: Directory of the OMPL benchmark logs, one per (region, space, query) (:func:`ompl_log.write_logs`).
OMPL_LOG_DIR = "ompl_benchmark"
RECORDING_NAME = "trials.mcap"
SUMMARY_NAME = "summary.txt"
LOCK_NAME = ".towerbench.lock"
#: A record's identity fields, in record order (a deliberate list: a new run setting is not in it until it is
#: added here). :meth:`TrialRunner.base_record` fills in the per-trial ones and takes the others from the spec.
BASE_FIELDS = (
    "planner",
    "planner_params",
    "region",
    "query",
    "query_name",
    "query_hash",
    "space",
    "seed",
    "trial_seed",
    "run",
    "margin",
    "collision",
    "time_limit",
    "max_iterations",
    "stop_at_first",
    "query_file",
    "execute",
    "manipulability_threshold",
    "split",
    "tower_variant",
    "code_commit",
    "code_dirty",
    "versions",
)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGINT ended the job (a subclass of KeyboardInterrupt, so it unwinds like Ctrl-C)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"terminated by signal {signum}")
        self.signum = signum


class _Stop:
    """The signal state of a running job: the first SIGTERM/SIGINT cancels the running trial."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def check(self) -> None:
        """Raise :class:`Terminated` if a signal arrived (called between trials)."""
        if self.signum is not None:
            raise Terminated(self.signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[_Stop]:
    """Turn SIGTERM and SIGINT into a cooperative stop while a job runs (main thread only).

    The first signal cancels the running planner call at its next deadline poll (raising from a signal
    handler while a native planner calls back into Python would abort the process); the cut trial is not
    recorded and :class:`Terminated` is raised between trials, so ``finally`` blocks finish the recording and
    close the world. A second signal raises at once.
    """
    stop = _Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, frame: Any) -> None:
        forward_signal(signum)  # a trial running in a fresh process cancels itself the same way
        if stop.signum is not None:
            raise Terminated(signum)
        stop.signum = signum
        request_cancel()

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        clear_cancel()


@contextlib.contextmanager
def run_dir_lock(out_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out_dir`` while a job writes it.

    Raises:
        OutputError: Another run holds it.
    """
    import fcntl

    path = out_dir / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise OutputError(
                f"{out_dir} is being written by another towerbench run (pid {holder}); "
                "wait for it to finish or choose another hydra.run.dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def open_recorder(path: Path) -> Any:
    """The MCAP recorder of a run (:class:`towerbench.experiment.recording.Recorder`)."""
    from towerbench.experiment.recording import Recorder  # loads mcap only for runs that record

    return Recorder(path)


def _metric_value(metrics: Any, name: str) -> Any:
    return metrics.get(name) if isinstance(metrics, dict) else getattr(metrics, name, None)


def _output_error(err: OSError) -> OutputError:
    where = err.filename or "the output directory"
    hint = " (disk full)" if err.errno == errno.ENOSPC else ""
    return OutputError(f"cannot write {where}: {err.strerror or err}{hint}")


class TrialRunner:
    """Runs the trials of one job and appends them to ``<out_dir>/results.jsonl``.

    Args:
        spec: The validated run configuration.
        out_dir: Output directory (Hydra's ``runtime.output_dir``).
        problem_factory: Builds the problem source (default: the one registered as ``spec.problem_factory``).
        recorder_factory: Builds the recorder from a path (default: :func:`open_recorder`).
    """

    def __init__(
        self,
        spec: RunSpec,
        out_dir: str | Path,
        problem_factory: ProblemFactory | None = None,
        recorder_factory: Callable[[Path], Any] | None = None,
    ) -> None:
        self.spec = spec
        self.out_dir = Path(out_dir)
        self.problem_factory = problem_factory or resolve_factory(spec.problem_factory)
        self.recorder_factory = recorder_factory or open_recorder
        self.results_path = self.out_dir / RESULTS_NAME
        self._ids: set[str] = set()

    # ------------------------------------------------------------------ setup
    def _planner_class(self) -> tuple[type[Planner], dict[str, Any]]:
        """The planner class and its parameters, as the spec resolved and checked them when it was made."""
        return get_planner_class(self.spec.planner), dict(self.spec.planner_params)

    def _query_indices(self, n: int) -> list[int]:
        if self.spec.queries is None:
            return list(range(n))
        bad = [q for q in self.spec.queries if not 0 <= q < n]
        if bad:
            where = f"query file {self.spec.query_file}" if self.spec.query_file else f"region {self.spec.region}"
            raise QueryError(f"query index(es) {bad} out of range: {where} has queries 0..{n - 1}")
        return list(self.spec.queries)

    def base_record(
        self, query: int, run: int, name: str, params: dict[str, Any], qhash: str | None, meta: dict[str, Any]
    ) -> dict[str, Any]:
        """The identity fields of one trial, with its ``trial_id``."""
        s = self.spec
        seed_int, _ = trial_seed(s.seed, s.region, query, run)
        commit, dirty = code_revision()
        trial = {
            "planner_params": params,
            "query": query,
            "query_name": name,
            "query_hash": qhash,
            "trial_seed": seed_int,
            "run": run,
            "code_commit": commit,
            "code_dirty": dirty,
            "versions": meta["versions"],
        }
        rec = {k: trial[k] if k in trial else getattr(s, k) for k in BASE_FIELDS}  # the rest: the spec's values
        rec["trial_id"] = trial_identity(rec)  # canonicalised as a reader will see it (JSON-clean values)
        return rec

    # ------------------------------------------------------------------ one trial
    def _collector(self, source: ProblemSource) -> Callable[[ProblemAPI, TrialOutcome], tuple[dict[str, Any], Any]]:
        """What the runner asks of each trial, in the process that ran it: the record's executability,
        metric and execution fields, and the metrics (for the recorder)."""
        s = self.spec

        def collect(problem: ProblemAPI, outcome: TrialOutcome) -> tuple[dict[str, Any], Any]:
            fields: dict[str, Any] = {}
            metrics = None
            result = outcome.result
            if outcome.success and result is not None and result.path is not None:
                path = np.asarray(result.path, float)
                fields.update(self.executability(problem, path))
                try:
                    metrics = source.metrics(problem, path)
                except TowerbenchError as err:
                    fields["error"] = f"metrics failed: {err}"
                else:
                    fields.update({k: _metric_value(metrics, k) for k in METRIC_FIELDS})
                if s.execute:
                    try:
                        fields.update(source.execute(problem, path))  # type: ignore[attr-defined]
                    except TowerbenchError as err:  # the trajectories could not be made: both modes failed
                        reason = f"parameterisation: {err}"
                        fields.update(
                            executed=False,
                            execution_reason=reason,
                            executed_waypoints=False,
                            execution_reason_waypoints=reason,
                        )
            return fields, metrics

        return collect

    @staticmethod
    def _record(base: dict[str, Any], trial: Trial[Any]) -> dict[str, Any]:
        """The trial's record (without host and start time) from its identity fields and outcome."""
        rec = dict(base)
        rec.update(dict.fromkeys(METRIC_FIELDS), **dict.fromkeys(EXECUTION_FIELDS))
        rec.update(executable=False, geometric_success=False, execution_failure=None, min_dense_manipulability=None)
        out = trial.outcome
        if out.result is None and out.status.startswith("invalid_"):  # the problem could not be built
            rec.update(
                status=out.status,
                error=out.error,
                time_s=0.0,
                first_solution_time_s=None,
                collision_checks=0,
                motion_checks=0,
                iterations=0,
                tree_sizes=[],
                progress=[],
            )
            return rec
        rec.update(outcome_fields(out))
        rec["executable"] = rec["geometric_success"]  # until the collector's executability verdict replaces it
        if trial.collected is not None:
            rec.update(trial.collected[0])
        return rec

    def executability(self, problem: ProblemAPI, path: np.ndarray) -> dict[str, Any]:
        """Executability of a geometric success: ``executable``, ``execution_failure``, ``min_dense_manipulability``.

        Problems without :meth:`~towerbench.problem.PlanningProblem.executability` (toy and plugin problems
        with no arm) keep the geometric outcome.
        """
        check = getattr(problem, "executability", None)
        if check is None:
            return {}
        # the planner's dense re-check has just checked collisions (exact checker, half the resolution)
        verdict = check(path, threshold=self.spec.manipulability_threshold, check_collision=False)
        return {
            "executable": bool(verdict.executable),
            "execution_failure": verdict.reason,
            # NaN (no dense path) is not JSON: null
            "min_dense_manipulability": float(m) if math.isfinite(m := float(verdict.min_manipulability)) else None,
        }

    # ------------------------------------------------------------------ the job
    def run(self) -> list[dict[str, Any]]:
        """Run every trial whose identity is not yet in ``results.jsonl``; returns this job's records.

        Raises:
            ConfigError, QueryError, UnknownPlannerError, AssetError: before any trial runs.
            OutputError: The run directory cannot be written or is locked by another run.
        """
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            with run_dir_lock(self.out_dir), stop_on_signals() as stop:
                return self._run_locked(stop)
        except OSError as err:
            raise _output_error(err) from err

    def _run_locked(self, stop: _Stop) -> list[dict[str, Any]]:
        s = self.spec
        if self.results_path.exists() and self.results_path.stat().st_size > 0 and not s.resume:
            raise ConfigError(f"{self.results_path} already has trials: pass resume=true or another hydra.run.dir")
        cls, params = self._planner_class()
        source = self.problem_factory(s)
        recorder = None
        try:
            names = source.query_names()
            meta = {"versions": versions(planner_distribution(s.planner))}
            qhash = getattr(source, "query_hash", None)
            difficulty = getattr(source, "query_difficulty", None)
            plan = [
                self.base_record(q, r, names[q], params, qhash(q) if qhash else f"name:{names[q]}", meta)
                for q in self._query_indices(len(names))
                for r in range(s.runs)
            ]
            if difficulty is not None:  # informational: the query's content (in query_hash) decides it
                for b in plan:
                    b["query_difficulty"] = difficulty(b["query"])
            self._ids = {b["trial_id"] for b in plan}
            with ResultsWriter(self.results_path) as writer:  # opening it quarantines invalid lines
                done = done_identities(self.results_path)
                todo = [b for b in plan if b["trial_id"] not in done]
                if len(todo) < len(plan):
                    log.info(
                        "resuming %s: %d of %d trials already done", self.results_path, len(plan) - len(todo), len(plan)
                    )
                if todo and hasattr(source, "warm_up"):
                    source.warm_up()  # compile kernels, build the world: never on a trial's clock
                recording = None
                if s.record and todo:
                    from towerbench.experiment.recording import attempt_path

                    recording = attempt_path(self.out_dir)
                    recorder = self.recorder_factory(recording)
                host = host_info()
                invalid_reported: set[int] = set()
                scene_written = False
                with TrialProgress(
                    len(plan), len(plan) - len(todo), f"{s.planner} r{s.region} {s.space}", enabled=s.progress
                ) as bar:
                    by_key = {(b["query"], b["run"]): b for b in todo}
                    started: list[_dt.datetime] = []

                    def before(key: TrialKey) -> None:
                        stop.check()
                        started.append(_dt.datetime.now().astimezone())  # the MCAP timeline starts trials here

                    trials = run_trials(
                        {s.planner: lambda: cls(**params)},
                        {q: functools.partial(source.problem, q) for q in sorted({b["query"] for b in todo})},
                        sorted({b["run"] for b in todo}),
                        budget=Budget(
                            time_limit=s.time_limit, max_iterations=s.max_iterations, stop_at_first=s.stop_at_first
                        ),
                        seed=s.seed,
                        region=s.region,
                        collect=self._collector(source),
                        skip=lambda key: (key.query, key.run) not in by_key,
                        before=before,
                    )
                    for trial in trials:
                        stop.check()  # a trial cut short by a signal is not a result
                        rec = self._record(by_key[trial.key.query, trial.key.run], trial)
                        rec.update(
                            host=host,
                            started_at=started[-1].isoformat(timespec="milliseconds"),
                            recording=None if recorder is None else recording.name,  # type: ignore[union-attr]
                        )
                        rec = writer.append(rec)
                        q = rec["query"]
                        if rec["status"] in INVALID_STATUSES and q not in invalid_reported:
                            invalid_reported.add(q)
                            log.warning(
                                "query %d (%s) is invalid: %s — recorded, the run goes on",
                                q,
                                rec.get("query_name"),
                                rec.get("error") or rec["status"],
                            )
                        if recorder is not None:
                            problem = trial.problem
                            if problem is None and not str(rec["status"]).startswith("invalid_"):
                                with contextlib.suppress(TowerbenchError):  # an isolated trial's, rebuilt (cheap)
                                    problem = source.problem(q)
                            if not scene_written and getattr(problem, "world", None) is not None:
                                scene_written = True  # the static tower, once per file
                                recorder = self._guarded(recorder, "scene", problem.world)  # type: ignore[union-attr]
                            if recorder is not None:
                                metrics = None if trial.collected is None else trial.collected[1]
                                result = trial.outcome.result
                                recorder = self._guarded(recorder, "trial", rec, problem, result, metrics)
                        bar.update(bool(rec["executable"]))
        finally:
            if recorder is not None:
                with contextlib.suppress(Exception):
                    recorder.close()
            source.close()
        records = self.experiment_records()
        self.write_ompl_log(records)
        return records

    def _guarded(self, recorder: Any, method: str, *args: Any) -> Any:
        """Call ``recorder.<method>(*args)``; after an error, close it and return None (stop recording)."""
        try:
            getattr(recorder, method)(*args)
        except Exception as err:  # the recording is a by-product: never lose the benchmark to it
            log.warning("MCAP recording stopped after an error in %s: %s: %s", method, type(err).__name__, err)
            with contextlib.suppress(Exception):
                recorder.close()
            return None
        return recorder

    def experiment_records(self) -> list[dict[str, Any]]:
        """The records of this job's trials (by identity): other settings in the same file are left out."""
        if not self.results_path.exists():
            return []
        seen: set[str] = set()
        out = []
        for r in iter_records(self.results_path):
            tid = record_identity(r)
            if tid in self._ids and tid not in seen:
                seen.add(tid)
                out.append(r)
        return out

    def write_ompl_log(self, records: Sequence[dict[str, Any]]) -> Path:
        """(Re)write the OMPL benchmark logs of ``records`` (one per query) atomically; returns their directory.

        A failed write keeps the old logs.
        """
        s = self.spec
        host = records[0]["host"] if records else host_info()
        path = self.out_dir / OMPL_LOG_DIR
        try:
            ompl_log.write_logs(
                path,
                records,
                experiment=f"towerbench-region{s.region}-{s.space}",
                properties={
                    "region": ("INTEGER", s.region),
                    "space": ("VARCHAR", s.space),
                    "base seed": ("INTEGER", s.seed),
                    "margin": ("REAL", s.margin),
                    "stop at first": ("BOOLEAN", s.stop_at_first),
                },
                seed=s.seed,
                time_limit=s.time_limit,
                host=str(host.get("hostname")),
                cpu=f"{host.get('cpu')} ({host.get('cores')} cores)",
                setup=json.dumps(dataclasses.asdict(s), sort_keys=True, indent=1),
                version=f"towerbench version {__version__}",
            )
        except OSError as err:
            raise _output_error(err) from err
        return path

    def write_summary(self, records: Sequence[dict[str, Any]]) -> str:
        """Write ``summary.txt`` atomically; returns the table."""
        table = format_summary(summarize(records))
        try:
            write_atomic(self.out_dir / SUMMARY_NAME, table)
        except OSError as err:
            raise _output_error(err) from err
        return table
