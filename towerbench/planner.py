"""Planner interface, budgets and deadlines, typed parameters, results and the plugin registry.

Planners are plugins found through the ``towerbench.planners`` entry-point group; towerbench's own
planners register the same way a third party would (see ``pyproject.toml``). Entry points are loaded
lazily: a broken plugin fails only when it is asked for.

Stopping: :meth:`Planner.solve` turns the :class:`Budget` into one :class:`Deadline` and hands it to the
planner's :meth:`Planner._solve`; every loop of a planner polls it (planners keep no clock of their own),
so a search that cannot make progress still ends at the time limit.

Parameters: each planner declares ``params_spec`` (a :class:`Param` per key: type, range, nullability);
:func:`validate_params` checks a configuration against it before any trial runs. A plugin without a spec
gets one inferred from its ``defaults``.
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
    NO_PATH = "no_path"  # the planner proved there is no path at its resolution (OMPL's INFEASIBLE)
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
        # the budget rules, in one place: the run config's validate() builds a Budget and shows these messages
        t = self.time_limit
        if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer, np.floating)) or not t > 0:
            raise ConfigError(f"time_limit must be > 0 seconds (a number), got {t!r}")  # `not t > 0`: NaN too
        n = self.max_iterations
        if n is not None and (isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n <= 0):
            raise ConfigError(f"max_iterations must be a positive integer or null, got {n!r}")
        if not isinstance(self.stop_at_first, (bool, np.bool_)):
            raise ConfigError(f"stop_at_first must be true or false, got {self.stop_at_first!r}")
        if math.isinf(t) and n is None and not self.stop_at_first:
            raise ConfigError("an unbounded budget: give a finite time_limit, max_iterations or stop_at_first=true")
        # normalized, so equal budgets compare (and hash) equal whatever numeric types built them
        object.__setattr__(self, "time_limit", float(t))
        object.__setattr__(self, "max_iterations", None if n is None else int(n))
        object.__setattr__(self, "stop_at_first", bool(self.stop_at_first))

    def iteration_cap(self, planner_cap: int | None) -> int | None:
        """The tighter of the budget's ``max_iterations`` and a planner's own cap (None: no cap)."""
        caps = [int(c) for c in (planner_cap, self.max_iterations) if c is not None]
        return min(caps) if caps else None

    def deadline(self, t0: float | None = None) -> Deadline:
        """The deadline of this budget, counted from ``t0`` (a ``time.perf_counter()`` reading; default now)."""
        return Deadline(self, t0)


#: Set by :func:`request_cancel` (a signal handler of the benchmark runner): every deadline reads as expired.
_cancel = [False]


def request_cancel() -> None:
    """Make every running and future :class:`Deadline` expire (async-signal-safe: sets one flag)."""
    _cancel[0] = True


def clear_cancel() -> None:
    """Undo :func:`request_cancel`."""
    _cancel[0] = False


class Deadline:
    """When a running search must stop: the wall-clock end of a :class:`Budget` on the monotonic clock.

    Made once per planning call by :meth:`Budget.deadline` (:meth:`Planner.solve` does it) and polled by
    every loop of a planner. Polling costs one ``time.perf_counter()`` call. Iteration caps and the
    first-solution stop stay with the planner, which reads them from :attr:`budget`.

    Args:
        budget: The budget.
        t0: Start time (a ``time.perf_counter()`` reading); ``None`` is now.

    Attributes:
        budget: The budget this deadline was made from.
        t0: Start time on the ``time.perf_counter()`` clock.
        end: ``t0 + budget.time_limit`` (``inf`` without a time limit).
    """

    __slots__ = ("budget", "end", "t0")

    def __init__(self, budget: Budget, t0: float | None = None) -> None:
        self.budget = budget
        self.t0 = time.perf_counter() if t0 is None else float(t0)
        self.end = self.t0 + budget.time_limit

    def elapsed(self) -> float:
        """Seconds since :attr:`t0`."""
        return time.perf_counter() - self.t0

    def remaining(self) -> float:
        """Seconds left (0 once expired or cancelled, ``inf`` without a time limit)."""
        return 0.0 if _cancel[0] else max(0.0, self.end - time.perf_counter())

    def expired(self) -> bool:
        """Whether the time limit has been reached (or the process asked every search to stop)."""
        return _cancel[0] or time.perf_counter() >= self.end

    # the budget's other stop conditions, so a plugin written against ``_solve(problem, budget, …)`` still reads
    # them from what it now receives
    @property
    def time_limit(self) -> float:
        """The budget's time limit (seconds)."""
        return self.budget.time_limit

    @property
    def max_iterations(self) -> int | None:
        """The budget's iteration cap."""
        return self.budget.max_iterations

    @property
    def stop_at_first(self) -> bool:
        """The budget's first-solution stop."""
        return self.budget.stop_at_first

    def iteration_cap(self, planner_cap: int | None) -> int | None:
        """:meth:`Budget.iteration_cap`."""
        return self.budget.iteration_cap(planner_cap)

    def __repr__(self) -> str:
        return f"Deadline(time_limit={self.budget.time_limit}, elapsed={self.elapsed():.3f})"


@dataclass
class PlanResult:
    """What every planner returns. Paths are in the planning space (``path``) and joint space.

    ``success`` is only ever True for an exact path that passed the dense re-check. The check counts are
    set by :meth:`Planner.solve` over the whole call (start/goal checks, search and dense re-check), so a
    planner never counts them itself.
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
    collision_checks: int = 0  # the problem's n_collision_checks made during the call
    motion_checks: int = 0  # its n_motion_checks
    disagreements: int = 0  # its n_disagreements (fast-vs-exact checker; 0 where the problem does not count)

    def summary(self) -> dict[str, Any]:
        """JSON-friendly dict (without bulky ``extra``)."""
        d = asdict(self)
        d.pop("extra")
        d["status"] = self.status.value
        d["path"] = None if self.path is None else np.asarray(self.path).tolist()
        return d


_NUMBER_TYPES = (int, float)


@dataclass(frozen=True)
class Param:
    """Declared type and range of one planner parameter.

    Args:
        type: ``bool``, ``int``, ``float``, ``str``, another type or a tuple of them; ``None`` accepts
            anything. Booleans are never ints or floats here; an ``int`` is accepted for a ``float``
            parameter (and converted), a float is never an ``int``.
        low: Lower bound of a number (``None``: unbounded).
        high: Upper bound of a number.
        low_inclusive: Whether ``low`` itself is allowed.
        high_inclusive: Whether ``high`` itself is allowed.
        nullable: Whether ``None`` is allowed (``null`` in the YAML: usually "automatic").
        choices: The allowed values, if the parameter is an enumeration.
        finite: Reject NaN and ±inf for floats.
        doc: One line saying what the parameter does.
    """

    type: type | tuple[type, ...] | None = float
    low: float | None = None
    high: float | None = None
    low_inclusive: bool = True
    high_inclusive: bool = True
    nullable: bool = False
    choices: tuple[Any, ...] | None = None
    finite: bool = True
    doc: str = ""

    def _types(self) -> tuple[type, ...]:
        if self.type is None:
            return ()
        return self.type if isinstance(self.type, tuple) else (self.type,)

    def describe(self) -> str:
        """What the parameter accepts, in words (e.g. ``a float in [0, 1] or null``)."""
        if self.choices is not None:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        elif self.type is None:
            text = "any value"
        else:
            names = [t.__name__ for t in self._types()]
            text = ("an " if names[0][0] in "aeiou" else "a ") + " or ".join(names)
            lo, hi = self.low, self.high
            if lo is not None and hi is not None:
                text += f" in {'[' if self.low_inclusive else '('}{lo:g}, {hi:g}{']' if self.high_inclusive else ')'}"
            elif lo is not None:
                text += f" {'>=' if self.low_inclusive else '>'} {lo:g}"
            elif hi is not None:
                text += f" {'<=' if self.high_inclusive else '<'} {hi:g}"
        return text + (" or null" if self.nullable else "")

    def check(self, value: Any) -> tuple[Any, str | None]:
        """Validate ``value``.

        Returns:
            ``(normalized value, None)`` when it is allowed (numpy scalars become Python ones, an int given
            for a float becomes a float), else ``(value, reason)`` with a short reason.
        """
        if value is None:
            return (None, None) if self.nullable else (value, "is null")
        if isinstance(value, np.generic):
            value = value.item()
        types = self._types()
        if types:
            value, reason = _check_type(value, types)
            if reason is not None:
                return value, reason
        if self.choices is not None and value not in self.choices:
            return value, "is not an allowed choice"
        if isinstance(value, float) and self.finite and not math.isfinite(value):
            return value, "is not finite"
        if isinstance(value, _NUMBER_TYPES) and not isinstance(value, bool) and not math.isnan(value):
            if self.low is not None and (value < self.low or (value == self.low and not self.low_inclusive)):
                return value, "is out of range"
            if self.high is not None and (value > self.high or (value == self.high and not self.high_inclusive)):
                return value, "is out of range"
        return value, None


def _check_type(value: Any, types: tuple[type, ...]) -> tuple[Any, str | None]:
    """``value`` as the first of ``types`` it is an instance of (bool is not a number; int → float)."""
    for t in types:
        if t is bool:
            if isinstance(value, bool):
                return value, None
        elif t is int:
            if isinstance(value, int) and not isinstance(value, bool):
                return value, None
        elif t is float:
            if isinstance(value, _NUMBER_TYPES) and not isinstance(value, bool):
                return float(value), None
        elif isinstance(value, t) and not (isinstance(value, bool) and t in (int, float)):
            return value, None
    return value, f"has type {type(value).__name__}"


def _infer_param(default: Any) -> Param:
    """The spec of an undeclared parameter, from its default: its type (``None``: anything)."""
    if default is None:
        return Param(type=None, nullable=True)
    if isinstance(default, bool):
        return Param(type=bool)
    if isinstance(default, int):
        return Param(type=int)
    if isinstance(default, float):
        return Param(type=float, finite=math.isfinite(default))
    return Param(type=type(default))


def param_specs(cls: type[Planner]) -> dict[str, Param]:
    """Every parameter's spec of planner class ``cls``: its ``params_spec``, inferred from ``defaults`` for
    the keys it does not declare (a plugin without a spec)."""
    declared = cls.params_spec
    return {key: declared[key] if key in declared else _infer_param(d) for key, d in cls.defaults.items()}


def validate_params(cls: type[Planner], params: dict[str, Any]) -> dict[str, Any]:
    """Resolve and validate a planner configuration before anything runs.

    Args:
        cls: The planner class.
        params: Given parameters (a subset of ``cls.defaults``).

    Returns:
        The resolved parameters: ``cls.defaults`` updated by ``params``, every value checked against its
        :class:`Param` and normalized (Python scalars; ints given for floats as floats).

    Raises:
        ConfigError: An unknown key, or a value of the wrong type or out of range (the message names the
            planner, the key, the value and what is allowed).
    """
    name = getattr(cls, "name", cls.__name__)
    unknown = sorted(set(params) - set(cls.defaults))
    if unknown:
        raise ConfigError(f"planner {name}: unknown parameter(s) {unknown}; known: {sorted(cls.defaults)}")
    specs = param_specs(cls)
    resolved: dict[str, Any] = {}
    for key, default in cls.defaults.items():
        value = params.get(key, default)
        checked, reason = specs[key].check(value)
        if reason is not None:
            raise ConfigError(f"planner {name}: parameter {key}={value!r} {reason}; expected {specs[key].describe()}")
        resolved[key] = checked
    return resolved


def check_space(cls: type[Planner], space: str) -> None:
    """The one rule of which spaces a planner plans in (checked by the run config and by :meth:`Planner.solve`).

    Raises:
        ConfigError: ``space`` is not in ``cls.spaces``.
    """
    if space not in cls.spaces:
        name = getattr(cls, "name", cls.__name__)
        raise ConfigError(f"planner {name!r} does not support space {space!r} (it supports {list(cls.spaces)})")


#: The problem's counters that :meth:`Planner.solve` differences (``n_disagreements`` is optional).
_COUNTERS = ("n_collision_checks", "n_motion_checks", "n_disagreements")


def problem_checks(problem: ProblemAPI) -> tuple[int, int, int]:
    """The problem's check counters ``(collision, motion, disagreements)``; 0 for one a problem does not keep."""
    collision, motion, disagree = (int(getattr(problem, n, 0) or 0) for n in _COUNTERS)
    return collision, motion, disagree


def _counted(result: PlanResult, problem: ProblemAPI, before: tuple[int, int, int]) -> PlanResult:
    """``result`` with the checks made since ``before`` (a :func:`problem_checks` reading)."""
    result.collision_checks, result.motion_checks, result.disagreements = (
        n - n0 for n, n0 in zip(problem_checks(problem), before, strict=True)
    )
    return result


class Planner:
    """Base class of planner plugins.

    Subclasses implement :meth:`_solve`; :meth:`solve` handles the space check, start/goal validation (typed
    status without searching), timing, check counting and the dense re-check of the returned path.

    Args:
        **params: Planner parameters (from the Hydra ``planner/<name>.yaml``); unknown keys raise.
    """

    #: Default parameters; subclasses override. Keys are the only accepted ``params``.
    defaults: ClassVar[dict[str, Any]] = {}
    #: Type and range of each parameter (keys of ``defaults``); undeclared keys are inferred from ``defaults``.
    params_spec: ClassVar[dict[str, Param]] = {}
    #: Which spaces the planner supports.
    spaces: ClassVar[tuple[str, ...]] = ("task", "joint")
    name: ClassVar[str] = "planner"
    #: The planner keeps process-global random state that a trial seed cannot reset (OMPL's RNG): the trial
    #: engine then runs each of its trials in a fresh process forked before any such state exists.
    isolate_trials: ClassVar[bool] = False

    def __init__(self, **params: Any) -> None:
        self.params: dict[str, Any] = validate_params(type(self), params)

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
            budget: Stop conditions; its :class:`Deadline` starts now.
            rng: A ``numpy.random.Generator`` or an integer seed; all randomness flows from it.
            progress: Called with ``(elapsed_s, best_cost)`` whenever the best cost improves.

        Returns:
            A :class:`PlanResult`; ``success`` implies the path passed ``problem.dense_check``; its check
            counts cover the whole call.
        """
        check_space(type(self), problem.space)
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        checks0 = problem_checks(problem)
        deadline = budget.deadline()
        for which, x in (("start", problem.start), ("goal", problem.goal)):
            if not problem.is_valid(x):
                status = Status.INVALID_START if which == "start" else Status.INVALID_GOAL
                return _counted(PlanResult(False, status, time_s=deadline.elapsed()), problem, checks0)
        try:
            result = self._solve(problem, deadline, gen, progress)
        except InvalidStateError as err:
            return _counted(PlanResult(False, Status(err.status), time_s=deadline.elapsed()), problem, checks0)
        result.time_s = deadline.elapsed()
        if result.status is Status.EXACT and result.path is not None:
            ok, _ = problem.dense_check(np.asarray(result.path, dtype=float))
            if not ok:
                result.success = False
                result.status = Status.DENSE_CHECK_FAILED
            else:
                result.success = True
        else:
            result.success = False
        return _counted(result, problem, checks0)

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        """Search; implemented by each planner.

        Args:
            problem: The (valid-start, valid-goal) problem.
            deadline: Polled by every loop of the search; ``deadline.budget`` has the iteration cap and
                ``stop_at_first``. Times reported in the result (first solution, progress) are
                ``deadline.elapsed()`` readings.
            rng: The random generator (all randomness flows from it).
            progress: Called with ``(elapsed_s, best_cost)`` whenever the best cost improves.
        """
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
