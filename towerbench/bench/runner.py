"""The trial loop of ``towerbench run``: seeds, problem reuse, metrics, the results store, resume.

One job = one planner × one region × one space over a list of queries × ``runs`` repeats. Trial seeds
derive from ``SeedSequence([seed, region, query, run])``, so every planner sees identical problems and
random streams. The :class:`World` (one PyBullet client) is built once per job, inside the job (never
pickled), and reused by every trial; each trial gets a fresh problem over it.

Where the problems come from is one swappable function (``problem_factory``: a :class:`RunSpec` →
:class:`ProblemSource`); the default, :func:`tower_problems`, serves the packaged frozen query sets or a
user ``query_file`` over the tower world.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import importlib
import json
import logging
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from towerbench import __version__
from towerbench.bench import ompl_log
from towerbench.bench.config import NAMED_QUERIES, RunSpec
from towerbench.bench.progress import TrialProgress
from towerbench.bench.results import (
    RESULTS_NAME,
    ResultsWriter,
    done_keys,
    host_info,
    iter_records,
    trial_key,
    versions,
)
from towerbench.errors import ConfigError, InvalidStateError, QueryError, TowerbenchError
from towerbench.planner import Budget, Planner, PlanResult, Status, get_planner_class, planner_distribution
from towerbench.problem_api import ProblemAPI

log = logging.getLogger(__name__)

OMPL_LOG_NAME = "ompl_benchmark.log"
RECORDING_NAME = "trials.mcap"
SUMMARY_NAME = "summary.txt"
INVALID_STATUSES = (Status.INVALID_START.value, Status.INVALID_GOAL.value)
_METRIC_FIELDS = (
    "cost_cm",
    "joint_length_rad",
    "smoothness",
    "min_manipulability",
    "mean_manipulability",
    "min_clearance_m",
    "joint_path",
    "ee_path",
)


#: Record fields of the simulated execution (``None`` when the trial was not executed).
_EXECUTION_FIELDS = ("executed", "execution_reason", "execution_min_manipulability", "execution_duration_s")


class ProblemSource(Protocol):
    """Problems of one job, by query index (owns the world; closed at the end of the job)."""

    region: int

    def query_names(self) -> list[str]:
        """Names of all queries, by index."""
        ...

    def problem(self, query: int) -> ProblemAPI:
        """A fresh, validated problem for query ``query``; raises :class:`InvalidStateError`."""
        ...

    def metrics(self, problem: ProblemAPI, path: np.ndarray) -> Any:
        """Path metrics with the :data:`_METRIC_FIELDS` attributes/keys (e.g. ``PathMetrics``)."""
        ...

    def execute(self, problem: ProblemAPI, path: np.ndarray) -> dict[str, Any]:
        """Execute a successful path in simulation: the :data:`_EXECUTION_FIELDS` of the record."""
        ...

    def close(self) -> None: ...


class TowerProblems:
    """The tower world's problems: one :class:`~towerbench.world.World` per job, reused by every trial.

    Args:
        region: Region id.
        space: ``task`` or ``joint``.
        margin: Collision margin (m).
        query_file: A user query file instead of the region's frozen set.
    """

    def __init__(
        self, region: int, space: str, margin: float, query_file: str | None = None, collision: str = "fast"
    ) -> None:
        from towerbench.queries import load_queries, load_query_file

        self.region = int(region)
        self.space = space
        self.margin = float(margin)
        self.collision = collision
        if query_file == NAMED_QUERIES:
            from towerbench.twin.named import load_named_queries

            self._queries = list(load_named_queries().values())
        else:
            self._queries = load_query_file(query_file) if query_file else load_queries(self.region)
        self._world: Any = None

    def query_names(self) -> list[str]:
        return [q.name for q in self._queries]

    def _get_world(self) -> Any:
        if self._world is None:  # built lazily: a job whose queries are all out of range builds none
            from towerbench.world import World

            self._world = World(self.region, margin=self.margin)
        return self._world

    def problem(self, query: int) -> ProblemAPI:
        from towerbench.problem import make_problem

        world = self._get_world()
        return make_problem(
            self.region, self._queries[query], self.space, self.margin, world=world, collision=self.collision
        )

    def metrics(self, problem: ProblemAPI, path: np.ndarray) -> Any:
        from towerbench.metrics import path_metrics

        return path_metrics(problem, path)  # type: ignore[arg-type]

    def execute(self, problem: ProblemAPI, path: np.ndarray) -> dict[str, Any]:
        from towerbench.twin.execution import execute_path

        ex = execute_path(self._get_world(), problem.path_joints(path))  # type: ignore[attr-defined]
        return {
            "executed": bool(ex.success),
            "execution_reason": ex.reason,
            "execution_min_manipulability": float(ex.min_manipulability),
            "execution_duration_s": float(ex.duration),
        }

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None


def tower_problems(spec: RunSpec) -> TowerProblems:
    """The default problem factory (``problem_factory: towerbench.bench.runner:tower_problems``)."""
    return TowerProblems(spec.region, spec.space, spec.margin, spec.query_file, spec.collision)


ProblemFactory = Callable[[RunSpec], ProblemSource]


def resolve_factory(ref: str) -> ProblemFactory:
    """Import ``module:function``."""
    module, _, attr = ref.partition(":")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"problem_factory {ref!r} cannot be imported: {err}") from err
    if not callable(obj):
        raise ConfigError(f"problem_factory {ref!r} is not callable")
    return obj


def trial_seed(seed: int, region: int, query: int, run: int) -> tuple[int, np.random.Generator]:
    """Integer seed (63-bit, fits SQLite) and Generator of one trial, both from the same SeedSequence."""
    ss = np.random.SeedSequence([seed, region, query, run])
    as_int = int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    return as_int, np.random.default_rng(ss)


def _metric_value(metrics: Any, name: str) -> Any:
    return metrics.get(name) if isinstance(metrics, dict) else getattr(metrics, name, None)


def open_recorder(path: Path) -> Any | None:
    """The MCAP recorder (``towerbench.bench.recording.Recorder``) if it is installed, else None."""
    try:
        from towerbench.bench.recording import Recorder
    except ImportError as err:
        log.info("MCAP recording skipped: %s", err)
        return None
    return Recorder(path)


class TrialRunner:
    """Runs the trials of one job and appends them to ``<out_dir>/results.jsonl``.

    Args:
        spec: The validated run configuration.
        out_dir: Output directory (Hydra's ``runtime.output_dir``).
        problem_factory: Builds the problem source (default: ``spec.problem_factory``).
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

    # ------------------------------------------------------------------ setup
    def _planner_class(self) -> type[Planner]:
        cls = get_planner_class(self.spec.planner)
        if self.spec.space not in cls.spaces:
            raise ConfigError(
                f"planner {self.spec.planner!r} supports spaces {cls.spaces}, not {self.spec.space!r}"
            )
        cls(**self.spec.planner_params)  # unknown parameters fail now, before any trial
        return cls

    def _query_indices(self, n: int) -> list[int]:
        if self.spec.queries is None:
            return list(range(n))
        bad = [q for q in self.spec.queries if not 0 <= q < n]
        if bad:
            where = (
                f"query file {self.spec.query_file}" if self.spec.query_file else f"region {self.spec.region}"
            )
            raise QueryError(f"query index(es) {bad} out of range: {where} has queries 0..{n - 1}")
        return list(self.spec.queries)

    def _base_record(self, query: int, run: int, name: str) -> dict[str, Any]:
        s = self.spec
        seed_int, _ = trial_seed(s.seed, s.region, query, run)
        return {
            "planner": s.planner,
            "region": s.region,
            "query": query,
            "query_name": name,
            "space": s.space,
            "seed": s.seed,
            "trial_seed": seed_int,
            "run": run,
            "margin": s.margin,
            "collision": s.collision,
            "time_limit": s.time_limit,
            "max_iterations": s.max_iterations,
            "stop_at_first": s.stop_at_first,
            "query_file": s.query_file,
            "execute": s.execute,
        }

    # ------------------------------------------------------------------ one trial
    def run_trial(
        self, source: ProblemSource, cls: type[Planner], query: int, run: int, name: str
    ) -> tuple[dict[str, Any], ProblemAPI | None, PlanResult | None, Any]:
        """Run one trial; returns (record without versions/host, problem, result, metrics)."""
        s = self.spec
        rec = self._base_record(query, run, name)
        planner = cls(**s.planner_params)
        rec["planner_params"] = dict(planner.params)
        empty = {k: None for k in _METRIC_FIELDS}
        failed = {
            "success": False,
            "time_s": 0.0,
            "first_solution_time_s": None,
            "collision_checks": 0,
            "motion_checks": 0,
            "iterations": 0,
            "tree_sizes": [],
            "progress": [],
            **empty,
        }
        try:
            problem = source.problem(query)
        except InvalidStateError as err:
            rec.update(failed, status=err.status, error=str(err))
            return rec, None, None, None
        _, rng = trial_seed(s.seed, s.region, query, run)
        budget = Budget(
            time_limit=s.time_limit, max_iterations=s.max_iterations, stop_at_first=s.stop_at_first
        )
        live: list[tuple[float, float]] = []
        checks0, motions0 = int(problem.n_config_checks), int(problem.n_motion_checks)
        disagree0 = int(getattr(problem, "n_disagreements", 0))
        t0 = time.perf_counter()
        try:
            result = planner.solve(problem, budget, rng, progress=lambda t, c: live.append((t, c)))
        except TowerbenchError:
            raise  # a configuration problem: stop the job (finished trials are already on disk)
        except Exception as err:  # a crashing plugin is a result, not the end of the sweep
            log.warning(
                "planner %s crashed on query %d run %d: %s: %s",
                s.planner,
                query,
                run,
                type(err).__name__,
                err,
                exc_info=log.isEnabledFor(logging.DEBUG),
            )
            rec.update(
                failed,
                status=Status.CRASH.value,
                time_s=time.perf_counter() - t0,
                collision_checks=int(problem.n_config_checks) - checks0,
                error=f"{type(err).__name__}: {err}",
            )
            return rec, problem, None, None
        rec.update(
            success=bool(result.success),
            status=Status(result.status).value,
            time_s=float(result.time_s),
            first_solution_time_s=result.first_solution_time_s,
            collision_checks=int(problem.n_config_checks) - checks0,
            motion_checks=int(problem.n_motion_checks) - motions0,
            iterations=int(result.iterations),
            tree_sizes=[int(n) for n in result.tree_sizes],
            progress=[[float(t), float(c)] for t, c in (result.progress or live)],
            planner_cost=result.cost,
            checker_disagreements=int(getattr(problem, "n_disagreements", 0)) - disagree0,
            error=None,
            **empty,
        )
        metrics = None
        if result.success and result.path is not None:
            try:
                metrics = source.metrics(problem, np.asarray(result.path, float))
            except TowerbenchError as err:
                rec["error"] = f"metrics failed: {err}"
            else:
                rec.update({k: _metric_value(metrics, k) for k in _METRIC_FIELDS})
        rec.update(dict.fromkeys(_EXECUTION_FIELDS))
        if s.execute and result.success and result.path is not None:
            try:
                rec.update(source.execute(problem, np.asarray(result.path, float)))
            except TowerbenchError as err:  # e.g. TOPP-RA found no profile: the execution failed
                rec.update(executed=False, execution_reason=f"parameterisation: {err}")
        return rec, problem, result, metrics

    # ------------------------------------------------------------------ the job
    def run(self) -> list[dict[str, Any]]:
        """Run every trial not yet in ``results.jsonl``; returns all records of this experiment.

        Raises:
            ConfigError, QueryError, UnknownPlannerError, AssetError: before any trial runs.
        """
        s = self.spec
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.results_path.exists() and self.results_path.stat().st_size > 0 and not s.resume:
            raise ConfigError(
                f"{self.results_path} already has trials: pass resume=true or another hydra.run.dir"
            )
        cls = self._planner_class()
        done = done_keys(self.results_path)
        source = self.problem_factory(s)
        recorder = None
        try:
            names = source.query_names()
            plan = [(q, r) for q in self._query_indices(len(names)) for r in range(s.runs)]
            todo = [(q, r) for q, r in plan if trial_key(self._base_record(q, r, "")) not in done]
            if len(todo) < len(plan):
                log.info(
                    "resuming %s: %d of %d trials already done",
                    self.results_path,
                    len(plan) - len(todo),
                    len(plan),
                )
            meta = {"versions": versions(planner_distribution(s.planner)), "host": host_info()}
            if s.record and todo:
                recorder = self.recorder_factory(self.out_dir / RECORDING_NAME)
            invalid_reported: set[int] = set()
            scene_written = False
            desc = f"{s.planner} r{s.region} {s.space}"
            with (
                ResultsWriter(self.results_path) as writer,
                TrialProgress(len(plan), len(plan) - len(todo), desc, enabled=s.progress) as bar,
            ):
                for q, r in todo:
                    rec, problem, result, metrics = self.run_trial(source, cls, q, r, names[q])
                    rec.update(meta, started_at=_dt.datetime.now().isoformat(timespec="seconds"))
                    rec = writer.append(rec)
                    if rec["status"] in INVALID_STATUSES and q not in invalid_reported:
                        invalid_reported.add(q)
                        log.warning(
                            "query %d (%s) is invalid: %s — recorded, the run goes on",
                            q,
                            names[q],
                            rec.get("error") or rec["status"],
                        )
                    if recorder is not None:
                        if not scene_written and getattr(problem, "world", None) is not None:
                            scene_written = True  # the static tower, once per file
                            recorder = self._guarded(recorder, "scene", problem.world)
                        if recorder is not None:
                            recorder = self._guarded(recorder, "trial", rec, problem, result, metrics)
                    bar.update(bool(rec["success"]))
        finally:
            if recorder is not None:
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
            log.warning(
                "MCAP recording stopped after an error in %s: %s: %s", method, type(err).__name__, err
            )
            with contextlib.suppress(Exception):
                recorder.close()
            return None
        return recorder

    def experiment_records(self) -> list[dict[str, Any]]:
        """Records in ``results.jsonl`` of this experiment (same region, space and seed)."""
        s = self.spec
        if not self.results_path.exists():
            return []
        return [
            r
            for r in iter_records(self.results_path)
            if (r.get("region"), r.get("space"), r.get("seed")) == (s.region, s.space, s.seed)
        ]

    def write_ompl_log(self, records: Sequence[dict[str, Any]]) -> Path:
        """(Re)write the OMPL benchmark log of ``records`` into the output directory."""
        s = self.spec
        host = records[0]["host"] if records else host_info()
        return ompl_log.write_log(
            self.out_dir / OMPL_LOG_NAME,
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


def summarize(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (planner, space): trial counts, success rate and time/cost statistics.

    Time and cost are over successful trials (the paper's tables); trials of invalid queries are
    counted apart and left out of the success rate.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["planner"], r["space"]), []).append(r)
    rows = []
    for (planner, space), rs in groups.items():
        valid = [r for r in rs if r["status"] not in INVALID_STATUSES]
        ok = [r for r in valid if r["success"]]
        times = [float(r["time_s"]) for r in ok]
        costs = [float(r["cost_cm"]) for r in ok if r.get("cost_cm") is not None]

        def sd(xs: list[float]) -> float | None:
            return statistics.stdev(xs) if len(xs) > 1 else (0.0 if xs else None)

        rows.append(
            {
                "planner": planner,
                "space": space,
                "trials": len(valid),
                "invalid": len(rs) - len(valid),
                "sr": 100.0 * len(ok) / len(valid) if valid else None,
                "time": statistics.fmean(times) if times else None,
                "time_sd": sd(times),
                "time_median": statistics.median(times) if times else None,
                "cost": statistics.fmean(costs) if costs else None,
                "cost_sd": sd(costs),
            }
        )
    return rows


def format_summary(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table of :func:`summarize` rows."""
    cols = [
        ("Planner", "planner", "{}"),
        ("Space", "space", "{}"),
        ("N", "trials", "{}"),
        ("Invalid", "invalid", "{}"),
        ("Time (s)", "time", "{:.3f}"),
        ("SD (s)", "time_sd", "{:.3f}"),
        ("Median (s)", "time_median", "{:.3f}"),
        ("Cost (cm)", "cost", "{:.2f}"),
        ("SD", "cost_sd", "{:.2f}"),
        ("SR (%)", "sr", "{:.1f}"),
    ]
    table = [[h for h, _, _ in cols]]
    for row in rows:
        table.append(["-" if row[k] is None else f.format(row[k]) for _, k, f in cols])
    widths = [max(len(line[i]) for line in table) for i in range(len(cols))]
    lines = [
        "  ".join(
            c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(line, widths, strict=True))
        )
        for line in table
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines) + "\n(time and cost over successful trials; SR over valid queries)\n"
