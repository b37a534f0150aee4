"""Generator of the screened query sets (maintainers; the benchmark loads the generated files).

One command regenerates a region's sets (``towerbench gen-queries region=<N> [space=task|joint|task_free]
[variant=<name>] [n=12] [seed=0]``; ``docs/benchmark.md`` lists the full sequence). Candidates are drawn
deterministically from ``seed``: a start from a random arm configuration (so IK exists there, on its branch),
the tool near the tower (within ``near`` of a member, like an operation target), a goal 0.15–0.45 m away with
the same tool orientation. Each candidate is screened by :mod:`towerbench.queries.screening` (well-posed
endpoints, feasibility decided by a planner-independent oracle, a difficulty label), about
``blocked_fraction`` of the kept queries have a blocked straight line, and the kept queries are dealt into
the disjoint ``tuning`` and ``test`` splits (a held-out tower variant only has ``test``).

The legacy frozen sets (``region<N>.json``, chosen by a ranked planner) stay loadable for the committed
results that reference them; nothing here rewrites them.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.errors import ConfigError
from towerbench.problem_api import SPACES
from towerbench.queries.model import QUERY_SET_SPLITS, Query, save_split
from towerbench.queries.screening import (
    DEFAULT_ORACLES,
    ENDPOINT_MANIPULABILITY_FLOOR,
    ENDPOINT_MIN_CLEARANCE,
    NARROW_INFLATION,
    OracleSpec,
    ScreeningCounts,
    assert_disjoint,
    assign_splits,
    screen_candidates,
)
from towerbench.types import FloatArray
from towerbench.world import World

log = logging.getLogger(__name__)

#: Planning spaces whose query sets the generator screens.
GEN_SPACES = SPACES  # every space
#: Name part of each space in the query names (``r<N>[-<variant>][-<tag>]-<split>-q<k>``; none for ``task``).
SPACE_TAGS = {"task": None, "joint": "j", "task_free": "tf"}


def _candidate(rng: np.random.Generator, world: World) -> tuple[FloatArray, int, FloatArray, FloatArray]:
    """A candidate (tool rotation, branch, start, goal): the start from a random arm configuration, so
    IK exists there; the goal 0.15–0.45 m away with the same tool orientation."""
    q = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER)
    t = world.base_pose @ rb.fk(q)
    d = rng.normal(size=3)
    goal = t[:3, 3] + d / np.linalg.norm(d) * rng.uniform(0.15, 0.45)
    return t[:3, :3].copy(), int(rb.branch_of(q)), t[:3, 3].copy(), goal


def iter_candidates(
    world: World,
    rng: np.random.Generator,
    near: float = 0.15,
    max_attempts: int = 500_000,
    tool_lower_bound: Callable[[FloatArray], float] | None = None,
) -> Iterator[Query]:
    """Candidate queries with both ends near the tower (tool within ``near`` of a member) and IK on one branch.

    ``tool_lower_bound(q)``, where given, is a cheap lower bound of the tool's distance to the tower: a bound
    above ``near`` rejects without asking PyBullet, so the candidates are the same, found faster.
    """
    from towerbench.problem import PlanningProblem

    tool_link = len(rb.ARM_LINKS) - 1
    nan = np.full(6, np.nan)
    for _ in range(max_attempts):
        rot, branch, start, goal = _candidate(rng, world)
        cand = Query(0, "", rot, branch, start, goal, nan, nan)
        prob = PlanningProblem(world, cand, "task")
        joints = [prob.to_joints(p) for p in (start, goal)]
        if any(j is None for j in joints):
            continue
        if tool_lower_bound is not None and any(tool_lower_bound(j) > near for j in joints):
            continue
        if any(world.link_clearances(j)[tool_link] > near for j in joints):
            continue
        yield cand


def _world(region: int, variant: str | None, margin: float) -> World:
    if variant is None:
        return World(region, margin=margin)
    from towerbench.world import variant_world

    return variant_world(variant, region, margin)


def generate_query_sets(
    region: int,
    n: int = 12,
    seed: int = 0,
    space: str = "task",
    variant: str | None = None,
    oracles: Sequence[OracleSpec] | None = None,
    blocked_fraction: float = 0.75,
    near: float = 0.15,
    margin: float = 0.005,
    max_attempts: int = 500_000,
) -> tuple[dict[str, list[Query]], ScreeningCounts]:
    """Generate the screened, split query sets of ``region`` for one planning space.

    Args:
        region: Region id.
        n: Queries per split.
        seed: Candidate seed (deterministic; the oracles' seed too).
        space: The planning space (``task``, ``joint`` or ``task_free``): endpoints, straight line and oracle are
            checked there (``task_free`` endpoints are at the query's tool rotation, tilt 0).
        variant: A held-out tower variant (:mod:`towerbench.tower.variants`): only a ``test`` split.
        oracles: Oracles (default: :data:`~towerbench.queries.screening.DEFAULT_ORACLES` of ``space``).
        blocked_fraction: Share of queries whose straight line is blocked.
        near: Largest tool–tower distance at an endpoint (m).
        margin: Collision margin (m) of the benchmark.
        max_attempts: Cap on candidates drawn.

    Returns:
        ``{split: queries}`` (renamed ``r<N>[-<variant>][-j|-tf]-<split>-q<k>``) and the screening counts.

    Raises:
        ConfigError: Unknown space or variant, or ``n < 1``.
    """
    if space not in GEN_SPACES:
        raise ConfigError(f"gen-queries: space must be one of {GEN_SPACES}, got {space!r}")
    if n < 1:
        raise ConfigError(f"gen-queries: n must be >= 1, got {n}")
    splits = ("test",) if variant else QUERY_SET_SPLITS
    rng = np.random.default_rng(seed)
    world = _world(region, variant, margin)
    inflated = _world(region, variant, margin + NARROW_INFLATION)
    try:
        kept, counts = screen_candidates(
            world,
            iter_candidates(world, rng, near, max_attempts),
            n * len(splits),
            space=space,
            oracles=oracles,
            inflated_world=inflated,
            seed=seed,
            blocked_fraction=blocked_fraction,
        )
    finally:
        world.close()
        inflated.close()
    if counts.kept < n * len(splits):
        log.warning("region %d: only %d of %d queries passed the screening", region, counts.kept, n * len(splits))
    labelled = [dataclasses.replace(q, difficulty=d.to_dict()) for q, d in kept]
    parts = assign_splits(labelled, region, splits)
    prefix = "-".join(p for p in (f"r{region}", variant, SPACE_TAGS[space]) if p)
    out = {
        split: [dataclasses.replace(q, id=i, name=f"{prefix}-{split}-q{i:02d}") for i, q in enumerate(qs)]
        for split, qs in parts.items()
    }
    assert_disjoint(out)
    return out, counts


def _meta(space: str, counts: ScreeningCounts, seed: int, oracles: Sequence[OracleSpec] | None) -> dict[str, Any]:
    used = DEFAULT_ORACLES[space] if oracles is None else oracles
    return {
        "screening": {
            "seed": seed,
            "endpoint_manipulability_floor": ENDPOINT_MANIPULABILITY_FLOOR,
            "endpoint_min_clearance_m": ENDPOINT_MIN_CLEARANCE,
            "narrow_inflation_m": NARROW_INFLATION,
            "oracles": [dataclasses.asdict(o) | {"params": dict(o.params)} for o in used],
            "counts": counts.to_dict(),
        }
    }


def generate_and_save(
    region: int,
    n: int = 12,
    seed: int = 0,
    directory: Path | None = None,
    space: str = "task",
    variant: str | None = None,
    oracles: Sequence[OracleSpec] | None = None,
) -> list[Path]:
    """Generate and write the screened query sets of ``region`` (one file per split) and update the index."""
    sets, counts = generate_query_sets(region, n=n, seed=seed, space=space, variant=variant, oracles=oracles)
    meta = _meta(space, counts, seed, oracles)
    return [
        save_split(region, split, qs, space=space, variant=variant, directory=directory, meta=meta)
        for split, qs in sets.items()
    ]
