"""Structured-config schemas of ``towerbench run`` (registered in Hydra's ConfigStore behind the YAML).

``conf/run.yaml`` (shipped as ``towerbench.conf``) starts its defaults list with ``run_schema``, so every
key below is typed: ``runs=abc`` fails at composition. Structured configs' ``__post_init__`` does not run
under Hydra, so :func:`validate` checks the composed config explicitly and returns a plain
:class:`RunSpec` for the runner.

Planners registered through the ``towerbench.planners`` entry points but without a
``conf/planner/<name>.yaml`` are stored as ``planner/<name>`` nodes (``params: {}``, the planner's own
defaults), so ``planner=<name>`` works for any installed plugin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import metadata, resources
from typing import Any

from omegaconf import MISSING, DictConfig, OmegaConf

from towerbench.errors import ConfigError, UnknownPlannerError

SCHEMA_NAME = "run_schema"
SPACES = ("task", "joint")
#: The default problem source: a name in the ``towerbench.problems`` entry-point group (plugins add others).
DEFAULT_PROBLEM_FACTORY = "tower"
#: ``query_file`` value selecting the packaged named queries (the paper's Tests A and B, Region 1).
NAMED_QUERIES = "named"


@dataclass
class PlannerConfig:
    """``conf/planner/<name>.yaml``: the registered planner name and its parameters."""

    name: str = MISSING
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class RegionConfig:
    """``conf/region/<id>.yaml``: which tower region the robot works in."""

    id: int = MISSING
    name: str = ""
    description: str = ""


@dataclass
class RunConfig:
    """The whole ``towerbench run`` config (``conf/run.yaml``).

    Attributes:
        planner: Planner group (``planner=<name>``).
        region: Region group (``region=<1|2|3>``).
        space: ``task`` (3-D tool-tip position) or ``joint`` (6-D).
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
    """

    planner: PlannerConfig = field(default_factory=PlannerConfig)
    region: RegionConfig = field(default_factory=RegionConfig)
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


def _yaml_planners() -> set[str]:
    folder = resources.files("towerbench.conf").joinpath("planner")
    try:
        return {p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml")}
    except (FileNotFoundError, NotADirectoryError):
        return set()


def register_configs() -> None:
    """Store the schemas (and plugin planners without a YAML) in Hydra's ConfigStore; idempotent."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name=SCHEMA_NAME, node=RunConfig)
    have_yaml = _yaml_planners()
    for ep in metadata.entry_points(group="towerbench.planners"):
        if ep.name not in have_yaml:
            cs.store(group="planner", name=ep.name, node=PlannerConfig(name=ep.name))


def validate(cfg: DictConfig | RunConfig | dict[str, Any]) -> RunSpec:
    """Check a composed config and return a :class:`RunSpec`.

    Raises:
        ConfigError: A value out of range (negative budget, bad space, bad region id, …).
        UnknownPlannerError: ``planner.name`` is not registered.
    """
    from towerbench.planner import available_planners

    d = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else dict(cfg)
    if not isinstance(d, dict):
        raise ConfigError("the run config must be a mapping")
    planner = d.get("planner") or {}
    name = planner.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("planner.name is missing: choose planner=<name>")
    if name not in available_planners():
        import difflib

        close = difflib.get_close_matches(name, available_planners(), n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(close)}?" if close else f"available: {', '.join(available_planners())}"
        raise UnknownPlannerError(f"unknown planner {name!r}; {hint}")
    params = planner.get("params") or {}
    if not isinstance(params, dict):
        raise ConfigError(f"planner.params must be a mapping, got {params!r}")
    region = (d.get("region") or {}).get("id")
    if not isinstance(region, int) or isinstance(region, bool) or region < 1:
        raise ConfigError(f"region must be a positive integer id, got {region!r}")
    space = d.get("space")
    if space not in SPACES:
        raise ConfigError(f"space must be one of {SPACES}, got {space!r}")
    time_limit = float(d.get("time_limit", math.nan))
    if not time_limit > 0:
        raise ConfigError(f"time_limit must be > 0 seconds, got {d.get('time_limit')}")
    max_it = d.get("max_iterations")
    if max_it is not None and int(max_it) <= 0:
        raise ConfigError(f"max_iterations must be a positive integer or null, got {max_it}")
    if math.isinf(time_limit) and max_it is None and not d.get("stop_at_first"):
        raise ConfigError(
            "an unbounded budget: give a finite time_limit, max_iterations or stop_at_first=true"
        )
    runs = int(d.get("runs", 0))
    if runs < 1:
        raise ConfigError(f"runs must be >= 1, got {runs}")
    seed = int(d.get("seed", 0))
    if seed < 0:
        raise ConfigError(f"seed must be >= 0 (numpy SeedSequence), got {seed}")
    queries = d.get("queries")
    if queries is not None:
        queries = tuple(int(q) for q in queries)
        if not queries:
            raise ConfigError("queries is empty: give indices, e.g. queries=[0,3], or null for all")
        if any(q < 0 for q in queries):
            raise ConfigError(f"query indices must be >= 0, got {list(queries)}")
        if len(set(queries)) != len(queries):
            raise ConfigError(f"duplicate query indices in {list(queries)}")
    margin = float(d.get("margin", math.nan))
    if not (margin >= 0 and math.isfinite(margin)):
        raise ConfigError(f"margin must be a finite distance >= 0 m, got {d.get('margin')}")
    collision = d.get("collision", "fast")
    if collision not in ("fast", "exact"):
        raise ConfigError(f"collision must be 'fast' or 'exact', got {collision!r}")
    if d.get("query_file") == NAMED_QUERIES and region != 1:
        raise ConfigError(f"query_file=named holds the paper's Tests A/B, which are in region 1, not region {region}")
    factory = str(d.get("problem_factory") or DEFAULT_PROBLEM_FACTORY)
    from towerbench.bench.problems import problem_factories

    if factory not in problem_factories():
        raise ConfigError(
            f"unknown problem_factory {factory!r}: registered problem sources are {', '.join(problem_factories())}"
        )
    return RunSpec(
        planner=name,
        planner_params=dict(params),
        region=region,
        space=space,
        time_limit=time_limit,
        stop_at_first=bool(d.get("stop_at_first", False)),
        max_iterations=None if max_it is None else int(max_it),
        runs=runs,
        seed=seed,
        queries=queries,
        margin=margin,
        query_file=d.get("query_file"),
        collision=collision,
        execute=bool(d.get("execute", False)),
        record=bool(d.get("record", True)),
        resume=bool(d.get("resume", True)),
        progress=bool(d.get("progress", True)),
        problem_factory=factory,
    )
