"""``towerbench train-sampler`` and its evaluation: fit the ``learned`` planner's sampling model.

Training (:func:`train_sampler_main`) runs a reference planner (default ``bbirrt``: anytime, informed,
so its paths are refined toward the shortest) with a time budget on the *training* queries of every
region — the one train/test split, every fourth query held out (:func:`towerbench.queries.model.episode_pool`)
— and fits :func:`towerbench.planners.learned_model.fit_sampler_model` to the successful paths::

    towerbench train-sampler [out=assets/models/learned_sampler.npz] [seed=0] [runs=3] [iterations=60]
        [time_limit=20.0] [planner=bbirrt] [regions=[1,2,3]] [max_components=8] [max_queries=null] [straight=false]

Evaluation (:func:`evaluate_main`) compares ``learned`` with ``rrt_star_connect`` (the same planner with
uniform sampling) on the *held-out* queries, stopping at the first solution, with paired seeds::

    towerbench eval-sampler [seeds=10] [time_limit=5.0] [out=leaderboard/learned_sampler.md]


On tower variants (:mod:`towerbench.training.sampler_variants`, :mod:`towerbench.training.sampler_heldout`):
train on generated queries of some variants, choose λ on tuning queries of those variants, evaluate on the
screened test queries of a held-out variant (anytime, costs at matched budgets)::

    towerbench train-sampler train_variants=[heavy_legs,bolts3,wide_gauge] regions=[1,2,3] runs=1
    towerbench eval-sampler variant=k_bracing model=leaderboard/rl/learned_sampler_variants.npz regions=[1]

Trials run through the one producer loop (:func:`towerbench.experiment.trial.run_trials`): seeds derive from
``SeedSequence([seed, region, query id, run])``, kernels are compiled before the first timed trial and an OMPL
reference planner's trials run in a fresh process each, as in ``towerbench run``.
"""

from __future__ import annotations

import json
import logging
import math
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import __version__, stats
from towerbench.args import format_usage, parse_overrides, wants_help
from towerbench.errors import ConfigError, InvalidStateError
from towerbench.experiment.trial import TrialOutcome, fixed, problems_of, run_trials, trial_seed, warm_up
from towerbench.planner import Budget, Planner, get_planner_class
from towerbench.planners.learned import LearnedSamplerRRTConnect, default_model_path
from towerbench.planners.learned_model import SamplerModel, fit_sampler_model
from towerbench.problem import make_problem
from towerbench.queries.model import Query, episode_pool, load_queries, queries_hash, query_file
from towerbench.training.sampler_heldout import (
    VARIANT_EVAL_DEFAULTS,
    endpoint_key,
    evaluate_variant,
    write_variant_table,
)
from towerbench.training.sampler_variants import (
    DEFAULT_TOWER,
    REFERENCE,
    VARIANT_MODEL,
    VARIANT_TRAIN_DEFAULTS,
    collect_variant_paths,
    reference_path,
    tune_lam,
)
from towerbench.world import World

log = logging.getLogger(__name__)

TRAIN_DEFAULTS: dict[str, Any] = {
    "out": None,  # None: the packaged assets/models/learned_sampler.npz
    "seed": 0,
    "runs": 3,
    "iterations": 60,  # iteration cap per reference run: the run, hence the model, does not depend on CPU speed
    "time_limit": 20.0,  # safety cap per reference run (s); a run stopped by it makes training timing-dependent
    "planner": "bbirrt",
    "regions": [1, 2, 3],
    "max_components": 8,
    "max_queries": None,  # cap of training queries per region (None: all); for quick tests
    "straight": False,  # also learn from straight-line-free queries (their paths only say "the straight line")
    **VARIANT_TRAIN_DEFAULTS,  # train_variants=[...]: generated queries on tower variants instead (sampler_variants)
}
EVAL_DEFAULTS: dict[str, Any] = {
    "model": None,
    "seed": 0,
    "seeds": 10,
    "time_limit": 5.0,
    "lam": None,  # None: the λ tuned at training (model metadata ``lam``), else 0.5
    "regions": [1, 2, 3],
    "out": "leaderboard/learned_sampler.md",
    **VARIANT_EVAL_DEFAULTS,  # variant=<name>: the held-out tower variant evaluation (sampler_heldout)
}
EVAL_COMMAND = "towerbench eval-sampler"


def trial_rng(seed: int, region: int, query: int, run: int) -> np.random.Generator:
    """The random generator of one trial: the trial engine's, as in ``towerbench run``."""
    return trial_seed(seed, region, query, run)[1]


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
    planner: Planner,
    regions: Sequence[int],
    runs: int,
    time_limit: float,
    seed: int,
    max_queries: int | None = None,
    straight: bool = False,
    iterations: int | None = None,
) -> tuple[dict[str, list], dict[str, np.ndarray], dict[str, Any]]:
    """Run ``planner`` on the training queries; successful paths per region.

    Queries whose straight line is free are skipped unless ``straight``: their shortest path is the
    segment itself, which the planner finds without help, and they would drown the detours that the
    sampler is there to learn.

    Returns:
        ``(paths, shoulders, info)``: region key → ``[(start, goal, path)]``, region key → bounds centre,
        and provenance (query ids, successes, query-set hashes).
    """
    paths: dict[str, list] = {}
    shoulders: dict[str, np.ndarray] = {}
    info: dict[str, Any] = {"training_queries": {}, "successes": {}, "trials": {}, "query_set_sha256": {}}
    budget = Budget(time_limit=float(time_limit), max_iterations=iterations)
    warm_up()  # compile the kernels before the first timed reference run
    for region in regions:
        key = str(region)
        train = episode_pool(load_queries(region), "train")
        if not straight:
            train = [q for q in train if not q.straight_line_free]
        if max_queries is not None:
            train = train[: int(max_queries)]
        info["query_set_sha256"][key] = queries_hash(json.loads(query_file(region).read_text())["queries"])
        paths[key] = []
        with World(region) as world:
            problems = _problems(world, region, train)
            info["training_queries"][key] = [q.id for q, _ in problems]
            if problems:  # the bounds centre of the region's task box (every query of a region has it)
                last = problems[-1][1]
                shoulders[key] = 0.5 * (np.asarray(last.lower) + np.asarray(last.upper))
            done = run_trials(
                {REFERENCE: fixed(planner)},
                problems_of((q.id, problem) for q, problem in problems),
                int(runs),
                budget=budget,
                seed=seed,
                region=region,
                collect=reference_path,
            )
            found = [t.collected for t in done if t.collected is not None]
            paths[key] += found
            ok = len(found)
            info["successes"][key] = ok
            info["trials"][key] = len(problems) * int(runs)
        log.info("region %d: %d/%d successful reference paths", region, ok, info["trials"][key])
    return paths, shoulders, info


def train_sampler(argv: Sequence[str]) -> tuple[SamplerModel, Path, float]:
    """Collect paths, fit and write the model; returns ``(model, path, seconds)``."""
    o = parse_overrides(argv, TRAIN_DEFAULTS, command="train-sampler", nullable=("iterations",))
    regions = [int(r) for r in o["regions"]]
    if not regions:
        raise ConfigError("regions must list at least one region")
    t0 = time.perf_counter()
    planner_cls = get_planner_class(str(o["planner"]))
    planner = planner_cls()
    if "task" not in planner.spaces:
        raise ConfigError(f"reference planner {o['planner']!r} must support the task space")
    tuning: list = []
    if o["train_variants"] is not None:
        warm_up()  # compile the kernels before the first timed reference run
        names = [str(v) for v in o["train_variants"]]
        paths, shoulders, info, tuning = collect_variant_paths(
            planner, {**o, "train_variants": [v for v in names if v != DEFAULT_TOWER]}, regions
        )
        split = "generated queries on the training variants: first n_tune per world tune λ, the next n_train are fitted"
        if DEFAULT_TOWER in names:  # the benchmark tower too: its frozen training split, as without variants
            more, more_shoulders, dinfo = collect_paths(
                planner, regions, int(o["runs"]), float(o["time_limit"]), int(o["seed"]), o["max_queries"],
                bool(o["straight"]), None if o["iterations"] is None else int(o["iterations"]),
            )  # fmt: skip
            for key, items in more.items():
                paths.setdefault(key, []).extend(items)
                if key in more_shoulders:
                    shoulders.setdefault(key, more_shoulders[key])
            for key in dinfo["training_queries"]:
                info["training_queries"][f"{DEFAULT_TOWER}/{key}"] = dinfo["training_queries"][key]
                info["successes"][f"{DEFAULT_TOWER}/{key}"] = dinfo["successes"][key]
                info["trials"][f"{DEFAULT_TOWER}/{key}"] = dinfo["trials"][key]
                # every frozen query of the benchmark tower (any split) counts as seen in training
                info["query_endpoints"] += [list(endpoint_key(q)) for q in load_queries(int(key))]
            info["train_variants"] = names
            split += f"; {DEFAULT_TOWER}: the benchmark tower's frozen training split (every fourth query held out)"
    else:
        paths, shoulders, info = collect_paths(
            planner,
            regions,
            int(o["runs"]),
            float(o["time_limit"]),
            int(o["seed"]),
            o["max_queries"],
            bool(o["straight"]),
            None if o["iterations"] is None else int(o["iterations"]),
        )
        split = "train = all but every fourth query (ids 3, 7, 11, ...)"
    metadata = {
        **info,
        "seed": int(o["seed"]),
        "runs": int(o["runs"]),
        "trial_seeds": "SeedSequence([seed, region, query_id, run])",
        "planner": str(o["planner"]),
        "planner_params": {k: v for k, v in planner.params.items() if isinstance(v, (int, float, str, bool))},
        "time_limit_s": float(o["time_limit"]),
        "iterations": o["iterations"],
        "space": "task",
        "split": split,
        "straight_line_free_queries_used": bool(o["straight"]),
        "towerbench_version": __version__,
        "command": " ".join(["towerbench train-sampler", *argv]),
    }
    model = fit_sampler_model(
        paths, shoulders, np.random.default_rng(int(o["seed"])), int(o["max_components"]), metadata=metadata
    )
    if o["train_variants"] is not None:
        lam, scores = tune_lam(model, tuning, o)
        model.metadata.update(lam=lam, lam_tuning=scores, tune_seeds=int(o["tune_seeds"]))
        model.metadata["tune_time_limit_s"] = float(o["tune_time_limit"])
    out = Path(o["out"]) if o["out"] is not None else default_model_path()
    if o["train_variants"] is not None and o["out"] is None:
        out = Path(VARIANT_MODEL)  # never over the shipped (default-tower) model
    elapsed = time.perf_counter() - t0
    model.metadata["train_wall_s"] = round(elapsed, 1)
    digest = model.save(out)
    log.info("wrote %s (sha256 %s, %d bytes) in %.1f s", out, digest[:12], out.stat().st_size, elapsed)
    return model, out, elapsed


#: What the two commands do, under their generated key list in ``--help``.
TRAIN_SUMMARY = (
    "Fit the learned planner's sampling model to reference paths on the training queries\n"
    "(out=null: the packaged assets/models/learned_sampler.npz; iterations=null: no iteration cap).\n"
)
EVAL_SUMMARY = "Compare learned with rrt_star_connect on the held-out queries and write a Markdown table.\n"


def train_sampler_main(argv: Sequence[str]) -> int:
    """``towerbench train-sampler [key=value ...]`` (keys: see :data:`TRAIN_DEFAULTS`); exit status."""
    if wants_help(argv):
        print(format_usage("train-sampler", TRAIN_DEFAULTS) + "\n" + TRAIN_SUMMARY, end="")
        return 0
    train_sampler(argv)
    return 0


# ------------------------------------------------------------------------------------------ evaluation
def evaluate(argv: Sequence[str]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Held-out comparison of ``learned`` and ``rrt_star_connect``; one row per region and planner."""
    o = parse_overrides(argv, EVAL_DEFAULTS, command="eval-sampler")
    o["lam"] = 0.5 if o["lam"] is None else float(o["lam"])
    planners: dict[str, Planner] = {
        "rrt_star_connect": get_planner_class("rrt_star_connect")(),
        "learned": LearnedSamplerRRTConnect(lam=float(o["lam"]), model=o["model"]),
    }
    budget = Budget(time_limit=float(o["time_limit"]), stop_at_first=True)
    o["iter_max"] = planners["learned"].params["iter_max"]
    warm_up()  # compile time is never charged to a trial
    rows = []
    pooled: dict[str, list] = {name: [] for name in planners}
    for region in [int(r) for r in o["regions"]]:
        test = episode_pool(load_queries(region), "test")
        with World(region) as world:
            problems = _problems(world, region, test)
            by_planner: dict[str, list] = {}
            for name, planner in planners.items():  # planner → query → run, as the committed table was made
                per_query: dict[int, list[TrialOutcome]] = {q.id: [] for q, _ in problems}
                done = run_trials(
                    {name: fixed(planner)},
                    problems_of((q.id, problem) for q, problem in problems),
                    int(o["seeds"]),
                    budget=budget,
                    seed=o["seed"],
                    region=region,
                )
                for trial in done:
                    per_query[trial.key.query].append(trial.outcome)
                for q, _ in problems:
                    rows.append(_row(region, str(q.id), name, per_query[q.id]))
                by_planner[name] = [r for rs in per_query.values() for r in rs]
                pooled[name] += by_planner[name]
            for name in planners:
                rows.append(_row(region, "all", name, by_planner[name], by_planner["rrt_star_connect"]))
                log.info("%s", rows[-1])
    for name in planners:
        rows.append(_row("all", "all", name, pooled[name], pooled["rrt_star_connect"]))
        log.info("%s", rows[-1])
    return rows, o


def _row(region: int | str, query: str, planner: str, results: list, baseline: list | None = None) -> dict[str, Any]:
    """Summary of one group of trials (engine outcomes); a failure's first-solution time is +inf.

    With ``baseline`` (the same trials, paired by seed, of ``rrt_star_connect``), ``p_time`` is the
    two-sided Wilcoxon signed-rank p-value of the paired first-solution times (failures at the budget).
    """
    # a crash (no result) counts as a failure after its measured time, with no iterations
    times = [float(r.result.first_solution_time_s) if r.success else math.inf for r in results]
    costs = [float(r.result.cost) for r in results if r.success]
    n = len(results)
    p_time = math.nan
    if baseline is not None and results is not baseline and n >= 6:

        def capped(rs: list) -> dict[int, float]:  # keyed by position: the pairs share their query and seed
            times = (r.result.first_solution_time_s if r.success else r.time_s for r in rs)
            return {i: math.nan if t is None else float(t) for i, t in enumerate(times)}

        p_time = stats.wilcoxon_paired(capped(results), capped(baseline)).p
    return {
        "region": region,
        "query": query,
        "planner": planner,
        "trials": n,
        "success": sum(r.success for r in results) / n if n else math.nan,
        # failures are +inf (slower than any success), which stats.median would drop
        "median_first_s": statistics.median(times) if n else math.nan,
        "median_cost_m": statistics.median(costs) if costs else math.nan,
        "median_iterations": (
            float(statistics.median([r.result.iterations if r.result else 0 for r in results])) if n else math.nan
        ),
        "p_time": p_time,
    }


def _fmt(x: float, digits: int) -> str:
    return (
        "—"
        if x is None or (isinstance(x, float) and math.isnan(x))
        else ("> budget" if math.isinf(x) else f"{x:.{digits}f}")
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
        f"{o['time_limit']} s, "
        + (
            "no iteration cap," if o["iter_max"] is None else f"the planners' iteration cap iter_max = {o['iter_max']},"
        ),
        f"{o['seeds']} seeds per query (paired: both planners get the same seeds).",
        "Held-out queries: every fourth query of each region (ids 3, 7, 11, …), never seen in training.",
        "Median first-solution time counts a failure as slower than any success; cost is the median",
        "task-space path length of the successful trials (m). Times include nothing but the search",
        "(the dense re-check is excluded). Paired p: two-sided Wilcoxon signed-rank test of `learned`'s",
        "first-solution times against `rrt_star_connect`'s on the same seeds (a failure counts its full run time).",
        "",
        f"Model: sha256 `{model.content_hash[:16]}…`, reference planner `{model.metadata.get('planner')}`, "
        f"towerbench {__version__}.",
        "",
        "| region | held-out query | planner | trials | success | median t_first (s) | median cost (m) |"
        " median iterations | paired p (t_first) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        query = "**all**" if r["query"] == "all" else r["query"]
        region = "**all**" if r["region"] == "all" else r["region"]
        lines.append(
            f"| {region} | {query} | `{r['planner']}` | {r['trials']} | "
            f"{100 * r['success']:.0f} % | {_fmt(r['median_first_s'], 3)} | {_fmt(r['median_cost_m'], 3)} | "
            f"{_fmt(float(r['median_iterations']), 0)} | {_fmt(r['p_time'], 3)} |"
        )
    lines += ["", "Produced by:", "", "```", cmd, "```", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def evaluate_main(argv: Sequence[str]) -> int:
    """``evaluate [key=value ...]`` (keys: see :data:`EVAL_DEFAULTS`): run and write the table; exit status."""
    if wants_help(argv):
        print(format_usage("eval-sampler", EVAL_DEFAULTS) + "\n" + EVAL_SUMMARY, end="")
        return 0
    o = parse_overrides(argv, EVAL_DEFAULTS, command="eval-sampler")
    if o["variant"] is not None:
        trials, ctx = evaluate_variant(o)
        log.info("%s", write_variant_table(trials, ctx, o, argv, Path(o["out"])))
        log.info("wrote %s", o["out"])
        return 0
    rows, o = evaluate(argv)
    write_table(rows, o, argv, Path(o["out"]))
    log.info("wrote %s", o["out"])
    return 0
