"""Where a job's problems come from: the :class:`ProblemSource` protocol and the tower world's source.

A job asks one source for its problems by query index. The source is chosen by name through the
``towerbench.problems`` entry-point group (``problem_factory: tower`` in ``conf/run.yaml``), so a config file
can only select a problem source that an installed distribution registered — never import an arbitrary
callable. Python callers (tests, notebooks) may hand :class:`~towerbench.experiment.runner.TrialRunner` a factory
directly.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from importlib import metadata
from typing import Any, Protocol

import numpy as np

from towerbench.errors import ConfigError, PlannerLoadError
from towerbench.experiment.config import NAMED_QUERIES, PROBLEMS_GROUP, RunSpec
from towerbench.problem_api import ProblemAPI

#: Record fields a source's metrics provide.
METRIC_FIELDS = (
    "cost_cm",
    "joint_length_rad",
    "smoothness",
    "min_manipulability",
    "mean_manipulability",
    "min_clearance_m",
    "joint_path",
    "ee_path",
    "joint_trajectory",
    "joint_trajectory_t",
    "joint_trajectory_timing",
)
#: Record fields of the simulated execution (``None`` when the trial was not executed).
EXECUTION_FIELDS = (
    "executed",
    "execution_reason",
    "execution_min_manipulability",
    "execution_duration_s",
    "executed_waypoints",
    "execution_reason_waypoints",
    "execution_min_manipulability_waypoints",
    "execution_duration_waypoints_s",
)


class ProblemSource(Protocol):
    """Problems of one job, by query index (owns the world; closed at the end of the job).

    Optional methods a source may add: ``query_hash(query) -> str`` (content hash that enters the trial
    identity; the query name is used otherwise), ``warm_up()`` (untimed preparation before the first trial)
    and ``execute(problem, path) -> dict`` (the :data:`EXECUTION_FIELDS`, and the execution's
    ``joint_trajectory_t``/``joint_trajectory_timing``, which replace the metrics' constant-speed timing).
    """

    region: int

    def query_names(self) -> list[str]:
        """Names of all queries, by index."""
        ...

    def problem(self, query: int) -> ProblemAPI:
        """A fresh, validated problem for query ``query``; raises :class:`InvalidStateError`."""
        ...

    def metrics(self, problem: ProblemAPI, path: np.ndarray) -> Any:
        """Path metrics with the :data:`METRIC_FIELDS` attributes/keys (e.g. ``PathMetrics``)."""
        ...

    def close(self) -> None: ...


class TowerProblems:
    """The tower world's problems: one :class:`~towerbench.world.World` per job, reused by every trial.

    Args:
        region: Region id.
        space: ``task`` or ``joint``.
        margin: Collision margin (m).
        query_file: A user query file (or ``named``) instead of the region's frozen set.
        collision: Planning collision backend (``fast`` or ``exact``).
        split: The screened query set of this split for ``space`` (None: the legacy frozen set).
        tower_variant: Plan on this held-out tower variant's world.
    """

    def __init__(
        self,
        region: int,
        space: str,
        margin: float,
        query_file: str | None = None,
        collision: str = "fast",
        split: str | None = None,
        tower_variant: str | None = None,
    ) -> None:
        from towerbench.queries.model import load_queries, load_query_file, load_split

        self.region = int(region)
        self.space = space
        self.margin = float(margin)
        self.collision = collision
        self.tower_variant = tower_variant
        if split is not None:
            self._queries = load_split(self.region, split, space=space, variant=tower_variant)
        elif query_file == NAMED_QUERIES:
            from towerbench.queries.named import load_named_queries

            self._queries = list(load_named_queries().values())
        else:
            self._queries = load_query_file(query_file, region=self.region) if query_file else load_queries(region)
        self._world: Any = None

    def query_names(self) -> list[str]:
        return [q.name for q in self._queries]

    def query_hash(self, query: int) -> str:
        from towerbench.queries.model import query_hash

        return query_hash(self._queries[query])

    def query_difficulty(self, query: int) -> dict[str, Any] | None:
        """The screening's difficulty label of ``query`` (None for the legacy frozen sets)."""
        d = self._queries[query].difficulty
        return None if d is None else dict(d)

    def _get_world(self) -> Any:
        if self._world is None and self.tower_variant is not None:
            from towerbench.world import variant_world

            self._world = variant_world(self.tower_variant, self.region, self.margin)
        if self._world is None:  # built lazily: a job whose trials are all done builds none
            from towerbench.world import World

            self._world = World(self.region, margin=self.margin)
        return self._world

    def warm_up(self) -> None:
        """Compile the kernels and build the world before the first timed trial."""
        from towerbench.experiment.trial import warm_up

        warm_up()
        self._get_world()

    def problem(self, query: int) -> ProblemAPI:
        from towerbench.problem import make_problem

        return make_problem(
            self.region,
            self._queries[query],
            self.space,
            self.margin,
            world=self._get_world(),
            collision=self.collision,
        )

    def metrics(self, problem: ProblemAPI, path: np.ndarray) -> Any:
        from towerbench.metrics import path_metrics

        return path_metrics(problem, path)  # type: ignore[arg-type]

    def execute(self, problem: ProblemAPI, path: np.ndarray) -> dict[str, Any]:
        """Both execution modes of :func:`towerbench.execution.execution_modes` (dense tracking, waypoints)."""
        from towerbench.execution import execution_modes

        return execution_modes(self._get_world(), problem, path)

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None


def tower_problems(spec: RunSpec) -> TowerProblems:
    """The default problem factory (``problem_factory: tower``)."""
    return TowerProblems(
        spec.region,
        spec.space,
        spec.margin,
        spec.query_file,
        spec.collision,
        split=getattr(spec, "split", None),
        tower_variant=getattr(spec, "tower_variant", None),
    )


ProblemFactory = Callable[[RunSpec], ProblemSource]


def resolve_factory(name: str) -> ProblemFactory:
    """The problem factory registered under ``name`` in the ``towerbench.problems`` group.

    Raises:
        ConfigError: No such name (the message lists the registered ones).
        PlannerLoadError: The entry point fails to load or is not callable.
    """
    eps = {ep.name: ep for ep in metadata.entry_points(group=PROBLEMS_GROUP)}
    if name not in eps:
        close = difflib.get_close_matches(name, list(eps), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown problem_factory {name!r}{hint}; registered: {', '.join(sorted(eps)) or 'none'}")
    try:
        obj = eps[name].load()
    except Exception as err:  # a broken plugin must not take the run down with a traceback
        raise PlannerLoadError(f"problem_factory {name!r} ({eps[name].value}) failed to load: {err}") from err
    if not callable(obj):
        raise PlannerLoadError(f"problem_factory {name!r} ({eps[name].value}) is not callable")
    return obj
