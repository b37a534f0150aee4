"""Planner interface, budgets, results and the plugin registry.

Planners are plugins found through the ``towerbench.planners`` entry-point group; towerbench's own
planners register the same way a third party would (see ``pyproject.toml``). Entry points are loaded
lazily: a broken plugin fails only when it is asked for.
"""

from __future__ import annotations

import difflib
import enum
import math
import time
from dataclasses import asdict, dataclass, field
from importlib import metadata
from typing import Any, ClassVar

import numpy as np

from towerbench.errors import ConfigError, InvalidStateError, PlannerLoadError, UnknownPlannerError
from towerbench.problem_api import ProblemAPI
from towerbench.types import FloatArray, ProgressCallback

ENTRY_POINT_GROUP = "towerbench.planners"


class Status(str, enum.Enum):
    """Outcome of one planning call (names follow OMPL's PlannerStatus)."""

    EXACT = "exact"
    TIMEOUT = "timeout"
    APPROXIMATE = "approximate"  # reached the budget with only an approximate path: a failure
    INVALID_START = "invalid_start"
    INVALID_GOAL = "invalid_goal"
    DENSE_CHECK_FAILED = "dense_check_failed"  # a returned path failed the dense re-check
    CRASH = "crash"


@dataclass(frozen=True)
class Budget:
    """When a planner must stop.

    Attributes:
        time_limit: Wall-clock seconds (``inf`` for none).
        max_iterations: Iteration cap (``None`` for none).
        stop_at_first: Stop as soon as the first exact solution is found (the deterministic mode).
    """

    time_limit: float = 5.0
    max_iterations: int | None = None
    stop_at_first: bool = False

    def __post_init__(self) -> None:
        if not (self.time_limit > 0):  # also rejects NaN
            raise ConfigError(f"time_limit must be > 0 seconds, got {self.time_limit}")
        if self.max_iterations is not None and self.max_iterations <= 0:
            raise ConfigError(f"max_iterations must be a positive integer, got {self.max_iterations}")
        if math.isinf(self.time_limit) and self.max_iterations is None and not self.stop_at_first:
            raise ConfigError("an unbounded budget: give a time limit, an iteration cap or stop_at_first")

    def iteration_cap(self, planner_cap: int | None) -> int | None:
        """The tighter of the budget's ``max_iterations`` and a planner's own cap (None: no cap)."""
        caps = [int(c) for c in (planner_cap, self.max_iterations) if c is not None]
        return min(caps) if caps else None


@dataclass
class PlanResult:
    """What every planner returns. Paths are in the planning space (``path``) and joint space.

    ``success`` is only ever True for an exact path that passed the dense re-check.
    """

    success: bool
    status: Status
    path: FloatArray | None = None  # (n, dim) planning-space waypoints
    time_s: float = 0.0
    first_solution_time_s: float | None = None
    iterations: int = 0
    tree_sizes: list[int] = field(default_factory=list)
    progress: list[tuple[float, float]] = field(default_factory=list)  # (time_s, best cost)
    cost: float | None = None  # cost in the planner's own metric (planning space)
    extra: dict[str, Any] = field(default_factory=dict)  # planner-specific diagnostics (trees, probes…)

    def summary(self) -> dict[str, Any]:
        """JSON-friendly dict (without bulky ``extra``)."""
        d = asdict(self)
        d.pop("extra")
        d["status"] = self.status.value
        d["path"] = None if self.path is None else np.asarray(self.path).tolist()
        return d


class Planner:
    """Base class of planner plugins.

    Subclasses implement :meth:`_solve`; :meth:`solve` handles start/goal validation (typed status
    without searching), timing, and the dense re-check of the returned path.

    Args:
        **params: Planner parameters (from the Hydra ``planner/<name>.yaml``); unknown keys raise.
    """

    #: Default parameters; subclasses override. Keys are the only accepted ``params``.
    defaults: ClassVar[dict[str, Any]] = {}
    #: Which spaces the planner supports.
    spaces: ClassVar[tuple[str, ...]] = ("task", "joint")
    name: ClassVar[str] = "planner"

    def __init__(self, **params: Any) -> None:
        unknown = set(params) - set(self.defaults)
        if unknown:
            raise ConfigError(
                f"{type(self).__name__}: unknown parameter(s) {sorted(unknown)}; known: {sorted(self.defaults)}"
            )
        self.params: dict[str, Any] = {**self.defaults, **params}

    def solve(
        self,
        problem: ProblemAPI,
        budget: Budget,
        rng: np.random.Generator | int,
        progress: ProgressCallback | None = None,
    ) -> PlanResult:
        """Plan from ``problem.start`` to ``problem.goal``.

        Args:
            problem: The planning problem (the plugin boundary).
            budget: Stop conditions.
            rng: A ``numpy.random.Generator`` or an integer seed; all randomness flows from it.
            progress: Called with ``(elapsed_s, best_cost)`` whenever the best cost improves.

        Returns:
            A :class:`PlanResult`; ``success`` implies the path passed ``problem.dense_check``.
        """
        if problem.space not in self.spaces:
            raise ConfigError(f"planner {self.name!r} does not support space {problem.space!r}")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        t0 = time.perf_counter()
        for which, x in (("start", problem.start), ("goal", problem.goal)):
            if not problem.is_valid(x):
                status = Status.INVALID_START if which == "start" else Status.INVALID_GOAL
                return PlanResult(False, status, time_s=time.perf_counter() - t0)
        try:
            result = self._solve(problem, budget, gen, progress)
        except InvalidStateError as err:
            return PlanResult(False, Status(err.status), time_s=time.perf_counter() - t0)
        result.time_s = time.perf_counter() - t0
        if result.status is Status.EXACT and result.path is not None:
            ok, _ = problem.dense_check(np.asarray(result.path, dtype=float))
            if not ok:
                result.success = False
                result.status = Status.DENSE_CHECK_FAILED
            else:
                result.success = True
        else:
            result.success = False
        return result

    def _solve(
        self,
        problem: ProblemAPI,
        budget: Budget,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        raise NotImplementedError


def available_planners() -> list[str]:
    """Names of all registered planners (without importing them)."""
    return sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP))


def planner_distribution(name: str) -> tuple[str, str] | None:
    """(distribution name, version) that provides planner ``name``, if known."""
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name and ep.dist is not None:
            return ep.dist.name, ep.dist.version
    return None


def get_planner_class(name: str) -> type[Planner]:
    """Load the planner class registered under ``name``.

    Raises:
        UnknownPlannerError: No such name (the message lists close matches).
        PlannerLoadError: The plugin is registered but fails to import or is not a Planner.
    """
    eps = {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    if name not in eps:
        close = difflib.get_close_matches(name, list(eps), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; available: {', '.join(sorted(eps))}"
        raise UnknownPlannerError(f"unknown planner {name!r}{hint}")
    try:
        cls = eps[name].load()
    except Exception as err:  # a broken plugin must not take the others down
        raise PlannerLoadError(f"planner {name!r} ({eps[name].value}) failed to load: {err}") from err
    if not (isinstance(cls, type) and issubclass(cls, Planner)):
        raise PlannerLoadError(f"planner {name!r} ({eps[name].value}) is not a towerbench.planner.Planner")
    return cls


def make_planner(name: str, **params: Any) -> Planner:
    """Instantiate the planner registered under ``name`` with ``params``."""
    return get_planner_class(name)(**params)
