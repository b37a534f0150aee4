"""Structured-config schemas of ``towerbench run`` (registered in Hydra's ConfigStore behind the YAML).

``conf/run.yaml`` (shipped as ``towerbench.conf``) starts its defaults list with ``run_schema``, so every
key below is typed: ``runs=abc`` fails at composition. Structured configs' ``__post_init__`` does not run
under Hydra, so :func:`validate` checks the composed config explicitly (once, inside the job) and returns
a plain :class:`RunSpec` for the runner, with the planner's parameters resolved and validated by the
planner class itself.

``region`` is a plain integer key, not a config group: Hydra parses ``region=2`` as an int, and an int is
not accepted as a config-group choice, so a group would need ``region="2"``.

Planners registered through the ``towerbench.planners`` entry points but without a
``conf/planner/<name>.yaml`` are stored as ``planner/<name>`` nodes holding the class's resolved
defaults, so ``planner=<name>`` and ``planner.params.<key>=<value>`` work for any installed plugin.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from importlib import metadata, resources
from typing import Any

from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from towerbench.errors import ConfigError, TowerbenchError, UnknownRegionError

log = logging.getLogger(__name__)

SCHEMA_NAME = "run_schema"
#: The planning spaces (tiers), as :data:`towerbench.problem.SPACES` (not imported here: no PyBullet at config time).
SPACES = ("task", "joint", "task_free")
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
    """``conf/planner/<name>.yaml``: the registered planner name and its parameters."""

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
            position control; :mod:`towerbench.twin.execution`) and record the outcome.
        record: Write an MCAP recording when the recorder is installed.
        resume: Skip trials already in the output dir's ``results.jsonl``.
        progress: Show a progress bar on stderr.
        problem_factory: Name of a problem source registered in the ``towerbench.problems`` entry-point group
            (``tower``: the tower world; plugins and tests register others). Never an import path.
        split: ``tuning`` or ``test``: the region's screened query set of that split for ``space``
            (``assets/queries/region<N>[.<space>].<split>.json``, :mod:`towerbench.bench.screening`); ``null``:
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


@dataclass(frozen=True)
class RunSpec:
    """A validated run configuration (plain Python values; picklable)."""

    planner: str
    planner_params: dict[str, Any]
    region: int
    space: str
    time_limit: float
    stop_at_first: bool
    max_iterations: int | None
    runs: int
    seed: int
    queries: tuple[int, ...] | None
    margin: float
    query_file: str | None
    collision: str = "fast"
    execute: bool = False
    record: bool = True
    resume: bool = True
    progress: bool = True
    problem_factory: str = DEFAULT_PROBLEM_FACTORY
    manipulability_threshold: float = 0.05
    split: str | None = None
    tower_variant: str | None = None


def _yaml_planners() -> set[str]:
    folder = resources.files("towerbench.conf").joinpath("planner")
    try:
        return {p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml")}
    except (FileNotFoundError, NotADirectoryError):
        return set()


def _planner_defaults(name: str) -> dict[str, Any]:
    """The resolved default parameters of planner ``name`` (``{}`` if the plugin fails to load)."""
    from towerbench.planner import get_planner_class

    try:
        params = dict(get_planner_class(name)().params)
        OmegaConf.create(params)  # only values a config can hold
    except (TowerbenchError, OmegaConfBaseException, ValueError) as err:
        # a broken plugin must not break composition: planner=<name> then fails in validate()
        log.warning("planner %r: its defaults are not in the config (%s)", name, err)
        return {}
    return params


def register_configs() -> None:
    """Store the schema (and plugin planners without a YAML) in Hydra's ConfigStore; idempotent.

    A plugin planner without a ``conf/planner/<name>.yaml`` is stored with its class's resolved
    defaults, so ``planner.params.<key>=<value>`` overrides any of its parameters.
    """
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name=SCHEMA_NAME, node=RunConfig)
    have_yaml = _yaml_planners()
    for ep in metadata.entry_points(group="towerbench.planners"):
        if ep.name not in have_yaml:
            cs.store(group="planner", name=ep.name, node=PlannerConfig(name=ep.name, params=_planner_defaults(ep.name)))


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _bool(d: dict[str, Any], key: str, default: bool) -> bool:
    value = d.get(key, default)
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
    from towerbench.queries import QUERY_SET_SPLITS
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

    The planner's parameters are resolved and validated by the planner class itself
    (``get_planner_class(name)(**params).params``), so a bad parameter is a config error before any
    trial runs and :attr:`RunSpec.planner_params` holds every parameter's value.

    Raises:
        ConfigError: A value of the wrong type or out of range (negative budget, bad space, ``runs=2.5``,
            ``execute=maybe``, a bad planner parameter, …).
        UnknownPlannerError: ``planner.name`` is not registered.
        UnknownRegionError: ``region`` is not a known region id.
        PlannerLoadError: The planner plugin fails to load.
    """
    from towerbench.planner import get_planner_class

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
    planner_cls = get_planner_class(name)  # UnknownPlannerError lists close matches
    resolved = dict(planner_cls(**params).params)  # ConfigError: unknown key, wrong type, out of range
    region = _region_id(d.get("region"))
    space = d.get("space", "task")
    if space not in SPACES:
        raise ConfigError(f"space must be one of {', '.join(SPACES)}, got {space!r}")
    if space not in planner_cls.spaces:
        raise ConfigError(f"planner {name!r} does not support space {space!r} (it supports {list(planner_cls.spaces)})")
    time_limit = d.get("time_limit", 5.0)
    if not _is_real(time_limit) or not time_limit > 0:  # also rejects NaN
        raise ConfigError(f"time_limit must be > 0 seconds (a number), got {time_limit!r}")
    time_limit = float(time_limit)
    max_it = d.get("max_iterations")
    if max_it is not None and (not _is_int(max_it) or max_it <= 0):
        raise ConfigError(f"max_iterations must be a positive integer or null, got {max_it!r}")
    stop_at_first = _bool(d, "stop_at_first", False)
    if math.isinf(time_limit) and max_it is None and not stop_at_first:
        raise ConfigError("an unbounded budget: give a finite time_limit, max_iterations or stop_at_first=true")
    runs = d.get("runs", 1)
    if not _is_int(runs) or runs < 1:
        raise ConfigError(f"runs must be an integer >= 1, got {runs!r}")
    seed = d.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (numpy SeedSequence), got {seed!r}")
    queries = _queries(d.get("queries"))
    margin = d.get("margin", 0.005)
    if not _is_real(margin) or not (margin >= 0 and math.isfinite(margin)):
        raise ConfigError(f"margin must be a finite distance >= 0 m, got {margin!r}")
    collision = d.get("collision", "fast")
    if collision not in ("fast", "exact"):
        raise ConfigError(f"collision must be 'fast' or 'exact', got {collision!r}")
    query_file = d.get("query_file")
    if query_file is not None and not isinstance(query_file, str):
        raise ConfigError(f"query_file must be a path, {NAMED_QUERIES!r} or null, got {query_file!r}")
    if query_file == NAMED_QUERIES and region != 1:
        raise ConfigError(f"query_file=named holds the paper's Tests A/B, which are in region 1, not region {region}")
    flags = {
        key: _bool(d, key, default)
        for key, default in (("execute", False), ("record", True), ("resume", True), ("progress", True))
    }
    threshold = d.get("manipulability_threshold", 0.05)
    if not _is_real(threshold) or not 0 <= threshold < 1:  # also rejects NaN
        raise ConfigError(f"manipulability_threshold must be a fraction of C_MAX in [0, 1), got {threshold!r}")
    split, variant = _split_and_variant(d.get("split"), d.get("tower_variant"), query_file)
    factory = str(d.get("problem_factory") or DEFAULT_PROBLEM_FACTORY)
    if factory not in problem_factories():
        raise ConfigError(
            f"unknown problem_factory {factory!r}: registered problem sources are {', '.join(problem_factories())}"
        )
    return RunSpec(
        planner=name,
        planner_params=resolved,
        region=region,
        space=space,
        time_limit=time_limit,
        stop_at_first=stop_at_first,
        max_iterations=max_it,
        runs=runs,
        seed=seed,
        queries=queries,
        margin=float(margin),
        query_file=query_file,
        collision=collision,
        problem_factory=factory,
        manipulability_threshold=float(threshold),
        split=split,
        tower_variant=variant,
        **flags,
    )
