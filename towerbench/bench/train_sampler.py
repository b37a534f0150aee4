"""``towerbench train-sampler`` and its evaluation: fit the ``learned`` planner's sampling model.

Training (:func:`train_sampler_main`) runs a reference planner (default ``bbirrt``: anytime, informed,
so its paths are refined toward the shortest) with a time budget on the *training* queries of every
region — the Gym env's split, every fourth query held out (:func:`towerbench.envs.tower_arm.split_queries`)
— and fits :func:`towerbench.planners.learned_model.fit_sampler_model` to the successful paths::

    towerbench train-sampler [out=assets/models/learned_sampler.npz] [seed=0] [runs=4] [time_limit=3.0]
        [planner=bbirrt] [regions=[1,2,3]] [max_components=8] [max_queries=null]

Evaluation (:func:`evaluate_main`) compares ``learned`` with ``rrt_star_connect`` (the same planner with
uniform sampling) on the *held-out* queries, stopping at the first solution, with paired seeds::

    python -m towerbench.bench.train_sampler evaluate [seeds=10] [time_limit=5.0] [out=leaderboard/learned_sampler.md]

Trial seeds derive from ``SeedSequence([seed, region, query id, run])``, as in ``towerbench run``.
"""

from __future__ import annotations

import json
import logging
import math
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import __version__
from towerbench.cli import parse_overrides
from towerbench.errors import ConfigError, InvalidStateError
from towerbench.planner import Budget, Planner, get_planner_class
from towerbench.planners.learned import LearnedSamplerRRTConnect, default_model_path
from towerbench.planners.learned_model import SamplerModel, fit_sampler_model
from towerbench.problem import make_problem
from towerbench.queries import Query, load_queries, queries_hash, query_file
from towerbench.world import World

log = logging.getLogger(__name__)

TRAIN_DEFAULTS: dict[str, Any] = {
    "out": None,  # None: the packaged assets/models/learned_sampler.npz
    "seed": 0,
    "runs": 4,
    "time_limit": 3.0,
    "planner": "bbirrt",
    "regions": [1, 2, 3],
    "max_components": 8,
    "max_queries": None,  # cap of training queries per region (None: all); for quick tests
}
EVAL_DEFAULTS: dict[str, Any] = {
    "model": None,
    "seed": 0,
    "seeds": 10,
    "time_limit": 5.0,
    "lam": 0.5,
    "regions": [1, 2, 3],
    "out": "leaderboard/learned_sampler.md",
}
EVAL_COMMAND = "python -m towerbench.bench.train_sampler evaluate"


def query_split(queries: Sequence[Query], split: str) -> list[Query]:
    """The ``"train"`` / ``"test"`` part of a query set: the Gym env's split (every fourth held out)."""
    from towerbench.envs.tower_arm import split_queries  # the one place the split is defined

    return split_queries(queries, split)


def trial_rng(seed: int, region: int, query: int, run: int) -> np.random.Generator:
    """The random generator of one trial (the same derivation as ``towerbench run``)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(region), int(query), int(run)]))


def _problems(world: World, region: int, queries: Sequence[Query]) -> list[tuple[Query, Any]]:
    """Problems of the queries whose start and goal are valid (others are skipped with a warning)."""
    out = []
    for q in queries:
        try:
            out.append((q, make_problem(region, q, "task", world=world)))
        except InvalidStateError as err:
            log.warning("region %d query %d skipped: %s", region, q.id, err)
    return out


def collect_paths(
    planner: Planner, regions: Sequence[int], runs: int, time_limit: float, seed: int, max_queries: int | None = None
) -> tuple[dict[str, list], dict[str, np.ndarray], dict[str, Any]]:
    """Run ``planner`` on the training queries; successful paths per region.

    Returns:
        ``(paths, shoulders, info)``: region key → ``[(start, goal, path)]``, region key → bounds centre,
        and provenance (query ids, successes, query-set hashes).
    """
    paths: dict[str, list] = {}
    shoulders: dict[str, np.ndarray] = {}
    info: dict[str, Any] = {"training_queries": {}, "successes": {}, "trials": {}, "query_set_sha256": {}}
    budget = Budget(time_limit=float(time_limit))
    for region in regions:
        key = str(region)
        train = query_split(load_queries(region), "train")
        if max_queries is not None:
            train = train[: int(max_queries)]
        info["query_set_sha256"][key] = queries_hash(json.loads(query_file(region).read_text())["queries"])
        paths[key] = []
        with World(region) as world:
            problems = _problems(world, region, train)
            info["training_queries"][key] = [q.id for q, _ in problems]
            ok = 0
            for q, problem in problems:
                shoulders[key] = 0.5 * (np.asarray(problem.lower) + np.asarray(problem.upper))
                for run in range(int(runs)):
                    res = planner.solve(problem, budget, trial_rng(seed, region, q.id, run))
                    if res.success and res.path is not None:
                        ok += 1
                        paths[key].append((problem.start.copy(), problem.goal.copy(), np.asarray(res.path)))
            info["successes"][key] = ok
            info["trials"][key] = len(problems) * int(runs)
        log.info("region %d: %d/%d successful reference paths", region, ok, info["trials"][key])
    return paths, shoulders, info


def train_sampler(argv: Sequence[str]) -> tuple[SamplerModel, Path, float]:
    """Collect paths, fit and write the model; returns ``(model, path, seconds)``."""
    o = parse_overrides(argv, TRAIN_DEFAULTS)
    regions = [int(r) for r in o["regions"]]
    if not regions:
        raise ConfigError("regions must list at least one region")
    t0 = time.perf_counter()
    planner_cls = get_planner_class(str(o["planner"]))
    planner = planner_cls()
    if "task" not in planner.spaces:
        raise ConfigError(f"reference planner {o['planner']!r} must support the task space")
    paths, shoulders, info = collect_paths(
        planner, regions, int(o["runs"]), float(o["time_limit"]), int(o["seed"]), o["max_queries"]
    )
    metadata = {
        **info,
        "seed": int(o["seed"]),
        "runs": int(o["runs"]),
        "trial_seeds": "SeedSequence([seed, region, query_id, run])",
        "planner": str(o["planner"]),
        "planner_params": {k: v for k, v in planner.params.items() if isinstance(v, (int, float, str, bool))},
        "time_limit_s": float(o["time_limit"]),
        "space": "task",
        "split": "train = all but every fourth query (ids 3, 7, 11, ...)",
        "towerbench_version": __version__,
    }
    model = fit_sampler_model(
        paths, shoulders, np.random.default_rng(int(o["seed"])), int(o["max_components"]), metadata=metadata
    )
    out = Path(o["out"]) if o["out"] is not None else default_model_path()
    elapsed = time.perf_counter() - t0
    model.metadata["train_wall_s"] = round(elapsed, 1)
    digest = model.save(out)
    log.info("wrote %s (sha256 %s, %d bytes) in %.1f s", out, digest[:12], out.stat().st_size, elapsed)
    return model, out, elapsed


def train_sampler_main(argv: Sequence[str]) -> int:
    """``towerbench train-sampler [key=value ...]`` (keys: see :data:`TRAIN_DEFAULTS`); exit status."""
    train_sampler(argv)
    return 0


# ------------------------------------------------------------------------------------------ evaluation
def evaluate(argv: Sequence[str]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Held-out comparison of ``learned`` and ``rrt_star_connect``; one row per region and planner."""
    from towerbench.planners.bbirrt import RRTStarConnect

    o = parse_overrides(argv, EVAL_DEFAULTS)
    planners: dict[str, Planner] = {
        "rrt_star_connect": RRTStarConnect(),
        "learned": LearnedSamplerRRTConnect(lam=float(o["lam"]), model=o["model"]),
    }
    budget = Budget(time_limit=float(o["time_limit"]), stop_at_first=True)
    rows = []
    for region in [int(r) for r in o["regions"]]:
        test = query_split(load_queries(region), "test")
        with World(region) as world:
            problems = _problems(world, region, test)
            for name, planner in planners.items():
                times, costs, iters, ok = [], [], [], 0
                for q, problem in problems:
                    for run in range(int(o["seeds"])):
                        res = planner.solve(problem, budget, trial_rng(o["seed"], region, q.id, run))
                        iters.append(res.iterations)
                        if res.success:
                            ok += 1
                            times.append(float(res.first_solution_time_s))
                            costs.append(float(res.cost))
                        else:
                            times.append(math.inf)  # censored at the budget: counts as slower than any success
                n = len(times)
                rows.append(
                    {
                        "region": region,
                        "planner": name,
                        "queries": [q.id for q, _ in problems],
                        "trials": n,
                        "success": ok / n if n else math.nan,
                        "median_first_s": statistics.median(times) if n else math.nan,
                        "median_cost_m": statistics.median(costs) if costs else math.nan,
                        "median_iterations": statistics.median(iters) if iters else math.nan,
                    }
                )
                log.info("%s", rows[-1])
    return rows, o


def _fmt(x: float, digits: int) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else (
        "> budget" if math.isinf(x) else f"{x:.{digits}f}"
    )


def write_table(rows: list[dict[str, Any]], o: dict[str, Any], argv: Sequence[str], path: Path) -> None:
    """The evaluation as Markdown, with the command that produced it."""
    model = SamplerModel.load(o["model"] or default_model_path())
    cmd = " ".join([EVAL_COMMAND, *argv])
    lines = [
        "# Learned sampler vs. uniform sampling (held-out queries)",
        "",
        f"`learned` (λ = {o['lam']}) and `rrt_star_connect` are the same RRT\\* Connect code; only the sampler",
        "differs. Task space, stop at the first solution, time budget "
        f"{o['time_limit']} s, {o['seeds']} seeds per query (paired: both planners get the same seeds).",
        "Held-out queries: every fourth query of each region (ids 3, 7, 11, …), never seen in training.",
        "Median first-solution time counts a failure as slower than any success; cost is the median",
        "task-space path length of the successful trials (m). Times include nothing but the search",
        "(the dense re-check is excluded).",
        "",
        f"Model: sha256 `{model.content_hash[:16]}…`, reference planner `{model.metadata.get('planner')}`, "
        f"towerbench {__version__}.",
        "",
        "| region | held-out queries | planner | trials | success | median t_first (s) | median cost (m) |"
        " median iterations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['region']} | {', '.join(map(str, r['queries']))} | `{r['planner']}` | {r['trials']} | "
            f"{100 * r['success']:.0f} % | {_fmt(r['median_first_s'], 3)} | {_fmt(r['median_cost_m'], 3)} | "
            f"{_fmt(float(r['median_iterations']), 0)} |"
        )
    lines += ["", "Produced by:", "", "```", cmd, "```", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def evaluate_main(argv: Sequence[str]) -> int:
    """``evaluate [key=value ...]`` (keys: see :data:`EVAL_DEFAULTS`): run and write the table; exit status."""
    rows, o = evaluate(argv)
    write_table(rows, o, argv, Path(o["out"]))
    log.info("wrote %s", o["out"])
    return 0


def _main(argv: Sequence[str]) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if argv and argv[0] == "evaluate":
        return evaluate_main(argv[1:])
    if argv and argv[0] == "train":
        return train_sampler_main(argv[1:])
    raise ConfigError("usage: python -m towerbench.bench.train_sampler {train|evaluate} [key=value ...]")


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
