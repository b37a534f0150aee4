"""Seeded trials of every registered planner give bit-identical paths to the recorded ones.

A regression fence for refactoring: every registered planner, in every space it supports, on three legacy
frozen queries (region 2 queries 0 and 1, region 1 query 0), seed 0, run 0. ``tests/data/seeded_paths.json``
holds, per case, the status, the success flag, the iteration count, the number of waypoints and the SHA-256 of
the path's float64 bytes; each case is replanned and compared bit for bit.

A trial here is a benchmark trial (``towerbench run``), rebuilt from the public API
(:func:`towerbench.problem.make_problem`, :mod:`towerbench.planner`) and the engine's fork helper
(:func:`towerbench.experiment.trial.in_fresh_process`), not through ``run_trials``, so the loop it fences is
not the loop that checks it:

* the Generator is ``default_rng(SeedSequence([seed, region, query, run]))``, the trial engine's derivation;
* one world per region, shared by its trials (as a job shares it), a fresh planner per trial;
* planners with ``isolate_trials`` (OMPL: its RNG is seeded once per process) solve in a forked child of a
  process that never started OMPL's RNG, exactly as the runner isolates them; the others solve in-process;
* the budget has no wall-clock stop (:data:`TIME_LIMIT_S` is never reached): the search stops on
  :data:`MAX_ITERATIONS` or the planner's own caps, so the path does not depend on machine speed or load.

Exception: ``ompl_prm`` and ``ompl_prm_star`` evaluate their termination condition from a second thread, so
they ignore ``max_iterations`` (they get ``stop_at_first``) and their roadmap depends on thread timing: their
path differs run to run even in a fresh seeded process (observed). For them only status, success and
iterations are compared; their fixture entries have ``path_sha256: null``.

Bit-identical means on the same software stack and CPU: numba compiles its kernels for the host CPU and the
fixture records where it was made (``environment``); a mismatch on another machine or after a numpy, numba,
OMPL or PyBullet upgrade names both environments in the failure, and the fixture is then regenerated there.

Selection: with ``-m "not slow"`` every planner runs once (task space, region 2 query 1), ``bbirrt`` in every
space and query and ``ompl_rrt_connect`` in every space: 33 cases, ~30-60 s on the 2 shared cores; the rest of
the 195-case product is ``@pytest.mark.slow`` (the whole module: 2-6 min, 1.5-3 CPU-minutes).

Regenerate the fixture (after a deliberate change of results; say why in the commit) with::

    python tests/test_seeded_paths.py --regenerate
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest

from towerbench.experiment.trial import in_fresh_process
from towerbench.planner import Budget, available_planners, get_planner_class, make_planner
from towerbench.problem import make_problem

FIXTURE = Path(__file__).parent / "data" / "seeded_paths.json"
FORMAT = "towerbench-seeded-paths/1"
SEED = 0
RUN = 0
#: (region, query) of the legacy frozen sets: trials of these succeed for most planners in every space.
QUERIES: tuple[tuple[int, int], ...] = ((2, 0), (2, 1), (1, 0))
SPACES = ("task", "joint", "task_free")
#: Iteration cap of every trial: the own bidirectional planners connect in 10-50 iterations (then refine 10).
MAX_ITERATIONS = 300
#: Far above any case's runtime (the slowest, ~12 s): a stop that never fires, so results do not depend on timing.
TIME_LIMIT_S = 600.0
#: Planners whose path is not reproducible for a seed (threaded OMPL termination, see the module docstring).
UNREPRODUCIBLE_PATHS = frozenset({"ompl_prm", "ompl_prm_star"})
#: The query of the default suite's one case per planner (its cheapest for most planners).
DEFAULT_QUERY = (2, 1)
#: Beyond one case per planner, the default suite runs these in every space and query ...
EVERY_CASE = ("bbirrt",)
#: ... and these (the OMPL bridge) in every space on :data:`DEFAULT_QUERY`.
EVERY_SPACE = ("ompl_rrt_connect",)

T = TypeVar("T")


def case_id(planner: str, space: str, region: int, query: int) -> str:
    """The name of a case (pytest id and fixture key), e.g. ``bbirrt-task-r2q1``."""
    return f"{planner}-{space}-r{region}q{query}"


def all_cases() -> list[tuple[str, str, int, int]]:
    """Every (planner, space, region, query) of the product, in a fixed order."""
    cases = []
    for name in available_planners():
        spaces = get_planner_class(name).spaces
        cases += [(name, s, r, q) for s in SPACES if s in spaces for r, q in QUERIES]
    return cases


def in_default_suite(planner: str, space: str, region: int, query: int) -> bool:
    """Whether a case is not marked slow: each planner once (task space), plus the wider coverage above."""
    if planner in EVERY_CASE:
        return True
    if (region, query) != DEFAULT_QUERY:
        return False
    spaces = get_planner_class(planner).spaces
    return planner in EVERY_SPACE or space == ("task" if "task" in spaces else spaces[0])


def budget_for(planner: str) -> Budget:
    """The trial budget: an iteration cap, no effective time limit (threaded OMPL planners: first solution)."""
    if getattr(get_planner_class(planner), "threaded_ptc", False):
        # they ignore max_iterations and refuse a budget without another stop
        return Budget(time_limit=TIME_LIMIT_S, stop_at_first=True)
    return Budget(time_limit=TIME_LIMIT_S, max_iterations=MAX_ITERATIONS)


def budget_record() -> dict[str, Any]:
    """The settings the fixture was made with (a changed setting needs a regenerated fixture)."""
    return {
        "seed": SEED,
        "run": RUN,
        "queries": [list(q) for q in QUERIES],
        "max_iterations": MAX_ITERATIONS,
        "time_limit_s": TIME_LIMIT_S,
        "unreproducible_paths": sorted(UNREPRODUCIBLE_PATHS),
    }


def environment() -> dict[str, str]:
    """Where the fixture is made (informational: the numerics of these decide the path bytes)."""
    from importlib import metadata

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    env = {"python": platform.python_version(), "machine": platform.machine(), "cpu": cpu}
    for dist in ("numpy", "numba", "ompl", "pybullet"):
        try:
            env[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            env[dist] = "absent"
    return env


def path_digest(path: Any) -> str | None:
    """SHA-256 of the path's float64 bytes (row-major), None without a path."""
    return None if path is None else hashlib.sha256(np.asarray(path, np.float64).tobytes()).hexdigest()


def run_case(planner: str, space: str, region: int, query: int, world: Any) -> dict[str, Any]:
    """Plan one seeded trial and return its fixture entry.

    Args:
        planner: Registered planner name.
        space: Planning space.
        region: Legacy region id.
        query: Query index in the region's frozen set.
        world: The region's world (shared by its trials, as in a benchmark job).
    """
    plugin = make_planner(planner)
    budget = budget_for(planner)

    def trial() -> dict[str, Any]:
        # problem and Generator are made where the trial runs (in the child for isolated planners), as the runner does
        problem = make_problem(region, query, space, world=world)
        rng = np.random.default_rng(np.random.SeedSequence([SEED, region, query, RUN]))
        live: list[tuple[float, float]] = []  # a progress callback, as the trial engine passes one
        res = plugin.solve(problem, budget, rng, progress=lambda t, c: live.append((t, c)))
        keep_path = planner not in UNREPRODUCIBLE_PATHS and res.path is not None
        return {
            "status": res.status.value,
            "success": bool(res.success),
            "iterations": int(res.iterations),
            "n_waypoints": len(res.path) if keep_path else None,
            "path_sha256": path_digest(res.path) if keep_path else None,
        }

    return in_fresh_process(trial) if plugin.isolate_trials else trial()


class Worlds:
    """One world per region, built on first use (every world is closed by :meth:`close`)."""

    def __init__(self) -> None:
        self._worlds: dict[int, Any] = {}

    def __getitem__(self, region: int) -> Any:
        if region not in self._worlds:
            self._worlds[region] = make_problem(region, 0, "task").world
        return self._worlds[region]

    def close(self) -> None:
        """Close every world built."""
        for world in self._worlds.values():
            world.close()
        self._worlds.clear()


def _warm_up() -> None:
    from towerbench.kernels import warm_up

    warm_up()  # compile or load every kernel before the first trial (it does not touch any RNG)


def regenerate(path: Path = FIXTURE) -> dict[str, Any]:
    """Run every case and write the fixture; returns its content."""
    _warm_up()
    worlds = Worlds()
    cases: dict[str, Any] = {}
    try:
        for planner, space, region, query in all_cases():
            key = case_id(planner, space, region, query)
            cases[key] = run_case(planner, space, region, query, worlds[region])
            print(key, cases[key], flush=True)
    finally:
        worlds.close()
    doc = {"format": FORMAT, "settings": budget_record(), "environment": environment(), "cases": cases}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return doc


# ---------------------------------------------------------------------------------------------- the tests


@pytest.fixture(scope="module")
def fixture_doc() -> dict[str, Any]:
    """The recorded fixture."""
    return json.loads(FIXTURE.read_text())


@pytest.fixture(scope="module")
def worlds() -> Iterator[Worlds]:
    """The regions' worlds for this module, kernels warm."""
    _warm_up()
    w = Worlds()
    yield w
    w.close()


def _params() -> list[Any]:
    out = []
    for planner, space, region, query in all_cases():
        marks = () if in_default_suite(planner, space, region, query) else (pytest.mark.slow,)
        out.append(pytest.param(planner, space, region, query, id=case_id(planner, space, region, query), marks=marks))
    return out


def test_fixture_matches_the_settings_and_the_registry(fixture_doc: dict[str, Any]) -> None:
    """The fixture was made with these settings and covers exactly today's planners × spaces × queries."""
    assert fixture_doc["format"] == FORMAT
    assert fixture_doc["settings"] == budget_record(), "settings changed: regenerate the fixture"
    expected = {case_id(*c) for c in all_cases()}
    assert set(fixture_doc["cases"]) == expected, "planners or spaces changed: regenerate the fixture"
    # the fence is only as good as its paths: most cases must have one
    solved = sum(1 for c in fixture_doc["cases"].values() if c["success"])
    assert solved >= 0.75 * len(expected)


@pytest.mark.parametrize(("planner", "space", "region", "query"), _params())
def test_seeded_trial_is_unchanged(
    planner: str, space: str, region: int, query: int, worlds: Worlds, fixture_doc: dict[str, Any]
) -> None:
    """The trial's status, success, iterations and path bytes are the recorded ones."""
    expected = fixture_doc["cases"][case_id(planner, space, region, query)]
    got = run_case(planner, space, region, query, worlds[region])
    recorded_env, env = fixture_doc["environment"], environment()
    where = "" if recorded_env == env else f" (fixture made on {recorded_env}, running on {env})"
    assert got == expected, f"seeded trial changed{where}"


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--regenerate", action="store_true", help=f"rewrite {FIXTURE}")
    args = parser.parse_args()
    if not args.regenerate:
        parser.error("nothing to do: pass --regenerate (the checks run under pytest)")
    doc = regenerate()
    print(f"wrote {FIXTURE} ({len(doc['cases'])} cases)")
