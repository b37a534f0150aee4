"""Structured-config schemas of ``towerbench run`` (registered in Hydra's ConfigStore behind the YAML).

``conf/run.yaml`` (shipped as ``towerbench.conf``) starts its defaults list with ``run_schema``, so every
key below is typed: ``runs=abc`` fails at composition. Structured configs' ``__post_init__`` does not run
under Hydra, so :func:`validate` checks the composed config explicitly (once, inside the job) and returns
a plain :class:`RunSpec` for the runner, with the planner's parameters resolved and validated by the
planner class itself.

``region`` is a plain integer key, not a config group: Hydra parses ``region=2`` as an int, and an int is
not accepted as a config-group choice, so a group would need ``region="2"``.

The ``planner`` config group has no YAML files: :func:`register_configs` stores one ``planner/<name>`` node
per planner registered through the ``towerbench.planners`` entry points (towerbench's own and any plugin's),
holding the class's resolved defaults. The planner class is the one source of its defaults, and
``planner=<name>`` and ``planner.params.<key>=<value>`` work for every installed planner. A user's
``--config-dir DIR`` with ``DIR/planner/<name>.yaml`` adds (or shadows) options as Hydra documents.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

from omegaconf import MISSING, DictConfig, OmegaConf

from towerbench.errors import ConfigError, UnknownRegionError
from towerbench.problem_api import SPACES

log = logging.getLogger(__name__)

SCHEMA_NAME = "run_schema"
#: Entry-point group of problem sources (``name = module:factory``; a factory takes a RunSpec).
PROBLEMS_GROUP = "towerbench.problems"
#: The default problem source: a name in the ``towerbench.problems`` entry-point group (plugins add others).
DEFAULT_PROBLEM_FACTORY = "tower"


def problem_factories() -> list[str]:
    """Names of the registered problem sources."""
    return sorted(ep.name for ep in metadata.entry_points(group=PROBLEMS_GROUP))


#: ``query_file`` value selecting the packaged named queries (the paper's Tests A and B, Region 1).
NAMED_QUERIES = "named"


@dataclass
class PlannerConfig:
    """A ``planner/<name>`` config node: the registered planner name and its parameters."""

    name: str = MISSING
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class RunConfig:
    """The whole ``towerbench run`` config (``conf/run.yaml``).

    Attributes:
        planner: Planner group (``planner=<name>``).
        region: Tower region id (``region=<1|2|3>``; a plain key, so ``-m region=1,2,3`` sweeps it).
        space: ``task`` (3-D tool-tip position), ``joint`` (6-D) or ``task_free`` (tool-tip position and the
            tool axis tilted within a 20° cone, 5-D; :mod:`towerbench.robot.task_free_compiled`).
        time_limit: Seconds per trial.
        stop_at_first: Stop at the first exact solution.
        max_iterations: Iteration cap per trial (``null``: none).
        runs: Repeats per query, each with its own derived seed.
        seed: Base seed; trial seeds derive from (seed, region, query, run).
        queries: Indices into the query set (``null``: all).
        margin: Collision margin (m).
        collision: Collision backend for planning: ``fast`` (conservative spheres) or ``exact`` (PyBullet);
            returned paths are always re-checked with the exact checker.
        query_file: Optional user query file (the frozen-set format) instead of the region's set; the
            named queries of the paper's Tests A/B are ``named`` (the packaged ``assets/queries/named.json``).
        execute: Time-parameterise and execute every successful path in simulation (TOPP-RA, PyBullet
            position control; :mod:`towerbench.execution`) and record the outcome.
        record: Write an MCAP recording when the recorder is installed.
        resume: Skip trials already in the output dir's ``results.jsonl``.
        progress: Show a progress bar on stderr.
        problem_factory: Name of a problem source registered in the ``towerbench.problems`` entry-point group
            (``tower``: the tower world; plugins and tests register others). Never an import path.
        split: ``tuning`` or ``test``: the region's screened query set of that split for ``space``
            (``assets/queries/region<N>[.<space>].<split>.json``, :mod:`towerbench.queries.screening`); ``null``:
            the legacy frozen set ``region<N>.json``. The leaderboard protocol runs ``split=test``.
        tower_variant: A held-out tower variant (:mod:`towerbench.tower.variants`; needs ``split=test``).
        manipulability_threshold: Execution threshold as a fraction of ``C_MAX``: a trial succeeds only if
            every configuration of its dense path is at or above it (and collision-free, without a branch
            flip); see :meth:`towerbench.problem.PlanningProblem.executability`.
    """

    planner: PlannerConfig = field(default_factory=PlannerConfig)
    region: int = 2
    space: str = "task"
    time_limit: float = 5.0
    stop_at_first: bool = False
    max_iterations: int | None = None
    runs: int = 1
    seed: int = 0
    queries: list[int] | None = None
    margin: float = 0.005
    collision: str = "fast"
    query_file: str | None = None
    execute: bool = False
    record: bool = True
    resume: bool = True
    progress: bool = True
    problem_factory: str = DEFAULT_PROBLEM_FACTORY
    manipulability_threshold: float = 0.05
    split: str | None = None
    tower_variant: str | None = None


#: The run settings: every field of :class:`RunConfig` but the planner group (a RunSpec splits it in two).
SETTINGS = tuple(f for f in dataclasses.fields(RunConfig) if f.name != "planner")
#: Settings whose validated type differs from the config's (a tuple: the spec is frozen and hashable).
_SPEC_TYPES = {"queries": "tuple[int, ...] | None"}


def _resolve_planner(spec: Any) -> None:
    """RunSpec's ``__post_init__``: check the planner's space and resolve its parameters, once.

    The planner class itself resolves and validates them (``cls(**params).params``), so a RunSpec however
    it was made (:func:`validate`, a test, ``dataclasses.replace``) holds every parameter's value.
    """
    from towerbench.planner import check_space, get_planner_class

    cls = get_planner_class(spec.planner)  # UnknownPlannerError lists close matches; PlannerLoadError
    check_space(cls, spec.space)
    # ConfigError: unknown key, wrong type, out of range
    object.__setattr__(spec, "planner_params", dict(cls(**spec.planner_params).params))


#: A validated run configuration (plain Python values; picklable; frozen): the planner's registered name
#: (``planner``) and its resolved parameters (``planner_params``), then :data:`SETTINGS` with RunConfig's
#: defaults. Derived from :class:`RunConfig`, so a run setting is declared once, there; constructing one
#: resolves the planner's parameters and checks its space (:func:`_resolve_planner`).
RunSpec = dataclasses.make_dataclass(
    "RunSpec",
    [
        ("planner", "str"),
        ("planner_params", "dict[str, Any]"),
        *(
            (f.name, _SPEC_TYPES.get(f.name, f.type), field(default=f.default, default_factory=f.default_factory))
            for f in SETTINGS
        ),
    ],
    frozen=True,
    namespace={
        "__module__": __name__,
        "__doc__": "A validated run configuration: the planner, its resolved parameters and RunConfig's settings.",
        "__post_init__": _resolve_planner,
    },
)


def _planner_defaults(ep: metadata.EntryPoint) -> dict[str, Any]:
    """The resolved default parameters of the planner behind ``ep`` (``{}`` if the plugin fails to load)."""
    from towerbench.planner import Planner

    try:
        cls = ep.load()
        if not (isinstance(cls, type) and issubclass(cls, Planner)):
            raise TypeError(f"{ep.value} is not a towerbench.planner.Planner")
        params = dict(cls().params)
        OmegaConf.create(params)  # only values a config can hold
    except Exception as err:  # a broken plugin must not break composition for the others
        # planner=<name> still composes (name only) and then fails in validate() with the typed load error
        log.warning("planner %r: its defaults are not in the config (%s)", ep.name, err)
        return {}
    return params


def planner_nodes() -> dict[str, PlannerConfig]:
    """The ``planner/<name>`` config of every installed planner: its name and its class's resolved defaults.

    The entry points are read once (each ``metadata.entry_points`` scan costs tens of ms at app start).
    """
    from towerbench.planner import ENTRY_POINT_GROUP

    eps = metadata.entry_points(group=ENTRY_POINT_GROUP)
    return {ep.name: PlannerConfig(name=ep.name, params=_planner_defaults(ep)) for ep in eps}


def register_configs() -> None:
    """Store the schema and every installed planner's ``planner/<name>`` node in Hydra's ConfigStore.

    Called at app start (:func:`towerbench.experiment.app.run_app`) and idempotent: storing a node again
    replaces it. Launchers that start worker processes (joblib, submitit, Ray) hand the ConfigStore to
    their workers with Hydra's singleton state, so sweeps see the same nodes.
    """
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name=SCHEMA_NAME, node=RunConfig)
    for name, node in planner_nodes().items():
        cs.store(group="planner", name=name, node=node)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _bool(d: dict[str, Any], key: str) -> bool:
    value = d[key]
    if not isinstance(value, bool):
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    return value


def _region_id(value: Any) -> int:
    """A known region id; also accepts the ``{id: N, ...}`` mapping of run configs saved before ``region`` was a key."""
    from towerbench.tower.regions import REGION_SPECS

    if isinstance(value, dict):
        value = value.get("id")
    if not _is_int(value) or value not in [spec.id for spec in REGION_SPECS]:
        valid = ", ".join(f"{spec.id} ({spec.name})" for spec in REGION_SPECS)
        raise UnknownRegionError(f"unknown region {value!r}; valid regions: {valid}")
    return value


def _queries(value: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or not all(_is_int(q) for q in value):
        raise ConfigError(f"queries must be a list of query indices, e.g. [0,3], or null for all; got {value!r}")
    queries = tuple(value)
    if not queries:
        raise ConfigError("queries is empty: give indices, e.g. queries=[0,3], or null for all")
    if any(q < 0 for q in queries):
        raise ConfigError(f"query indices must be >= 0, got {list(queries)}")
    if len(set(queries)) != len(queries):
        raise ConfigError(f"duplicate query indices in {list(queries)}")
    return queries


def _split_and_variant(split: Any, variant: Any, query_file: str | None) -> tuple[str | None, str | None]:
    """Check ``split`` and ``tower_variant`` (a variant's queries are held out: only ``split=test``)."""
    from towerbench.queries.model import QUERY_SET_SPLITS
    from towerbench.tower.variants import variant_names

    if split is not None and split not in QUERY_SET_SPLITS:
        raise ConfigError(f"split must be one of {', '.join(QUERY_SET_SPLITS)} or null, got {split!r}")
    if split is not None and query_file is not None:
        raise ConfigError(f"split={split} and query_file={query_file} both choose the queries: give one")
    if variant is not None:
        if variant not in variant_names():
            raise ConfigError(f"unknown tower_variant {variant!r}; choose one of {', '.join(variant_names())}")
        if split != "test":
            raise ConfigError(f"tower_variant={variant} is a held-out test set: run it with split=test")
    return split, variant


def validate(cfg: DictConfig | RunConfig | dict[str, Any]) -> RunSpec:
    """Check a composed config and return a :class:`RunSpec`.

    A setting missing from a plain dict takes :class:`RunConfig`'s default. The budget is checked by
    :class:`~towerbench.planner.Budget` itself; the planner's parameters are resolved and validated by the
    planner class (``get_planner_class(name)(**params).params``, when the RunSpec is made), so a bad
    parameter is a config error before any trial runs and :attr:`RunSpec.planner_params` holds every
    parameter's value.

    Raises:
        ConfigError: A value of the wrong type or out of range (negative budget, bad space, ``runs=2.5``,
            ``execute=maybe``, a bad planner parameter, …).
        UnknownPlannerError: ``planner.name`` is not registered.
        UnknownRegionError: ``region`` is not a known region id.
        PlannerLoadError: The planner plugin fails to load.
    """
    from towerbench.planner import Budget

    d = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else dict(cfg)
    if not isinstance(d, dict):
        raise ConfigError("the run config must be a mapping")
    planner = d.get("planner") or {}
    if not isinstance(planner, dict):
        raise ConfigError(f"planner must be a mapping with a name, got {planner!r}: choose planner=<name>")
    name = planner.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("planner.name is missing: choose planner=<name>")
    params = planner.get("params") or {}
    if not isinstance(params, dict):
        raise ConfigError(f"planner.params must be a mapping, got {params!r}")
    v = {f.name: d.get(f.name, f.default) for f in SETTINGS}  # the settings, RunConfig's defaults filled in
    v["region"] = _region_id(v["region"])
    if v["space"] not in SPACES:
        raise ConfigError(f"space must be one of {', '.join(SPACES)}, got {v['space']!r}")
    # ConfigError with the budget's own message (the one set of budget rules)
    budget = Budget(time_limit=v["time_limit"], max_iterations=v["max_iterations"], stop_at_first=v["stop_at_first"])
    v.update(time_limit=budget.time_limit, max_iterations=budget.max_iterations, stop_at_first=budget.stop_at_first)
    if not _is_int(v["runs"]) or v["runs"] < 1:
        raise ConfigError(f"runs must be an integer >= 1, got {v['runs']!r}")
    if not _is_int(v["seed"]) or v["seed"] < 0:
        raise ConfigError(f"seed must be an integer >= 0 (numpy SeedSequence), got {v['seed']!r}")
    v["queries"] = _queries(v["queries"])
    margin = v["margin"]
    if not _is_real(margin) or not (margin >= 0 and math.isfinite(margin)):
        raise ConfigError(f"margin must be a finite distance >= 0 m, got {margin!r}")
    v["margin"] = float(margin)
    if v["collision"] not in ("fast", "exact"):
        raise ConfigError(f"collision must be 'fast' or 'exact', got {v['collision']!r}")
    query_file = v["query_file"]
    if query_file is not None and not isinstance(query_file, str):
        raise ConfigError(f"query_file must be a path, {NAMED_QUERIES!r} or null, got {query_file!r}")
    if query_file == NAMED_QUERIES and v["region"] != 1:
        raise ConfigError(
            f"query_file=named holds the paper's Tests A/B, which are in region 1, not region {v['region']}"
        )
    for key in ("execute", "record", "resume", "progress"):
        _bool(v, key)
    threshold = v["manipulability_threshold"]
    if not _is_real(threshold) or not 0 <= threshold < 1:  # also rejects NaN
        raise ConfigError(f"manipulability_threshold must be a fraction of C_MAX in [0, 1), got {threshold!r}")
    v["manipulability_threshold"] = float(threshold)
    v["split"], v["tower_variant"] = _split_and_variant(v["split"], v["tower_variant"], query_file)
    factory = v["problem_factory"] = str(v["problem_factory"] or DEFAULT_PROBLEM_FACTORY)
    if factory not in problem_factories():
        raise ConfigError(
            f"unknown problem_factory {factory!r}: registered problem sources are {', '.join(problem_factories())}"
        )
    return RunSpec(planner=name, planner_params=params, **v)  # resolves the parameters, checks the space
