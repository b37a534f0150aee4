"""Training data of the learned sampler on tower variants, and the choice of λ on tuning queries.

``towerbench train-sampler train_variants=[heavy_legs,bolts3,wide_gauge] [regions=[1,2,3]] [n_train=6]
[n_tune=2] [tune_lams=[0.1,0.25,0.5]] ...`` trains the ``learned`` planner's model on towers that are not
the held-out one (:mod:`towerbench.tower.variants`), on queries generated there:

* **queries** — the candidates of :func:`towerbench.queries.generator.iter_candidates` (:func:`candidates`) on
  each (variant, region) world, seeded by ``query_seed``, the region and the variant; screened cheaply:
  the benchmark's endpoint test (:func:`towerbench.queries.screening.endpoint_rejection`: valid for both
  checkers, not near-singular, 8 mm from the steel) and a blocked straight line (a free one teaches
  nothing). No oracle: a query enters only if the reference planner solves it, and only its paths are
  learned from. Generation stops at ``gen_time_limit`` seconds per world;
* ``default`` in ``train_variants`` adds the benchmark tower's frozen training split (as without variants);
* **fit / tune** — the first ``n_tune`` kept queries of every world are *tuning* queries (one reference run,
  to know they are feasible; never fitted), the next ``n_train`` are fitted (``runs`` reference runs each);
* **λ** — the share of model samples is chosen on the tuning queries only: every ``tune_lams`` value and
  uniform sampling (``rrt_star_connect``) run ``tune_seeds`` paired seeds, stop at the first solution,
  ``tune_time_limit`` s; the chosen λ has at least uniform's tuning successes and the smallest total
  first-solution time (a failure counts the budget), ties to the smaller λ. It is stored in the model's
  metadata (``lam``) and used by ``towerbench eval-sampler`` unless ``lam=`` is given.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.errors import ConfigError, TowerbenchError
from towerbench.experiment.trial import TrialOutcome, fixed, run_trials
from towerbench.planner import Budget, Planner, get_planner_class
from towerbench.planners.learned import LearnedSamplerRRTConnect
from towerbench.planners.learned_model import SamplerModel
from towerbench.problem import PlanningProblem
from towerbench.problem_api import ProblemAPI
from towerbench.queries.generator import iter_candidates
from towerbench.queries.model import Query
from towerbench.queries.screening import endpoint_rejection
from towerbench.tower.variants import variant_names
from towerbench.training.sampler_heldout import endpoint_key
from towerbench.world import variant_world

log = logging.getLogger(__name__)

#: ``train-sampler`` keys of variant training (merged into :data:`towerbench.training.sampler.TRAIN_DEFAULTS`).
VARIANT_TRAIN_DEFAULTS: dict[str, Any] = {
    "train_variants": None,  # tower variants to train on (None: the default tower's training split)
    "n_train": 6,  # fitted queries per (variant, region)
    "n_tune": 2,  # tuning queries per (variant, region): λ is chosen on them, never fitted
    "query_seed": 0,
    "gen_time_limit": 60.0,  # query generation deadline per (variant, region) world (s)
    "tune_lams": [0.1, 0.25, 0.5],
    "tune_seeds": 3,
    "tune_time_limit": 1.0,
}
#: The name, in ``train_variants``, of the benchmark tower itself (its frozen training split is used).
DEFAULT_TOWER = "default"
#: Where ``train-sampler train_variants=[...]`` writes its model when ``out`` is not given.
VARIANT_MODEL = "leaderboard/rl/learned_sampler_variants.npz"
#: Tool–tower distance (m) of a generated endpoint, as in ``towerbench gen-queries``.
NEAR = 0.15
#: The planner label of the reference runs in :func:`run_trials` (one planner: the label names no choice).
REFERENCE = "reference"


def reference_path(problem: ProblemAPI, outcome: TrialOutcome) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(start, goal, path)`` of a successful reference trial (else None): a :func:`run_trials` ``collect``.

    Computed where the trial ran, so it works for a planner whose trials run in a fresh process too.
    """
    res = outcome.result
    if res is None or not res.success or res.path is None:
        return None
    return problem.start.copy(), problem.goal.copy(), np.asarray(res.path)


def check_variants(names: Sequence[str]) -> list[str]:
    """The variant names, validated (a :class:`ConfigError` lists the known ones)."""
    known = variant_names()
    out = [str(n) for n in names]
    bad = [n for n in out if n not in known]
    if bad or not out:
        raise ConfigError(
            f"train_variants must list tower variants from {', '.join(known)} (or {DEFAULT_TOWER!r}), got {list(names)}"
        )
    return out


def candidates(
    world: Any, rng: np.random.Generator, near: float = NEAR, max_attempts: int = 200_000
) -> Iterator[Query]:
    """The candidates of :func:`towerbench.queries.generator.iter_candidates`, decided the same way, cheaper.

    The generator's own loop with the compiled lower bound of the tool distance
    (:class:`towerbench.collision.distance.LinkClearances`) as its pre-filter: a bound above ``near`` rejects
    (PyBullet's distance is at least the bound), otherwise PyBullet decides.
    ``tests/training/test_learned_variants.py`` checks the two yield the same queries.
    """
    from towerbench.collision.distance import LinkClearances

    fast = LinkClearances(world)
    tool = len(rb.ARM_LINKS) - 1
    yield from iter_candidates(world, rng, near, max_attempts, tool_lower_bound=lambda q: fast(q, 0.5)[tool])


def generate_queries(
    world: Any, region: int, variant: str, n: int, seed: int, time_limit: float
) -> tuple[list[tuple[Query, PlanningProblem]], Counter[str]]:
    """Up to ``n`` cheaply screened, straight-line-blocked task queries on ``world`` (see the module doc).

    Returns:
        ``[(query, problem)]`` in generation order (joints filled in) and the screening counts.
    """
    rng = np.random.default_rng([int(seed), int(region), variant_names().index(variant)])
    counts: Counter[str] = Counter()
    kept: list[tuple[Query, PlanningProblem]] = []
    t_end = time.monotonic() + float(time_limit)
    for cand in candidates(world, rng):
        if len(kept) >= n or time.monotonic() > t_end:
            break
        counts["candidates"] += 1
        try:
            prob = PlanningProblem(world, cand, "task")
            exact = PlanningProblem(world, cand, "task", collision="exact")
        except (TowerbenchError, ValueError):  # no IK on the query's branch: not a candidate
            counts["invalid_endpoint"] += 1
            continue
        reason = endpoint_rejection(prob, exact)
        if reason is not None:
            counts[reason] += 1
            continue
        if prob.is_motion_valid(prob.start, prob.goal):
            counts["straight_line_free"] += 1
            continue
        q = dataclasses.replace(
            cand,
            id=len(kept),
            name=f"r{region}-{variant}-gen-q{len(kept):02d}",
            start_joints=prob.to_joints(prob.start),
            goal_joints=prob.to_joints(prob.goal),
            straight_line_free=False,
        )
        kept.append((q, PlanningProblem(world, q, "task")))
    counts["kept"] = len(kept)
    if len(kept) < n:
        log.warning("%s region %d: %d of %d training queries in %.0f s", variant, region, len(kept), n, time_limit)
    return kept, counts


def collect_variant_paths(
    planner: Planner, o: dict[str, Any], regions: Sequence[int]
) -> tuple[dict[str, list], dict[str, np.ndarray], dict[str, Any], list[tuple[str, int, Query]]]:
    """Reference paths on the training variants' generated queries, and the tuning queries.

    Args:
        planner: The reference planner.
        o: The parsed ``train-sampler`` keys.
        regions: Regions of every variant.

    Returns:
        ``(paths, shoulders, info, tuning)``: region key → ``[(start, goal, path)]`` pooled over the variants,
        region key → bounds centre, provenance, and ``[(variant, region, query)]`` for :func:`tune_lam`.
    """
    variants = check_variants(o["train_variants"]) if o["train_variants"] else []
    budget = Budget(time_limit=float(o["time_limit"]), max_iterations=o["iterations"])
    n_fit, n_tune = int(o["n_train"]), int(o["n_tune"])
    if n_fit < 1 or n_tune < 0:
        raise ConfigError(f"n_train must be >= 1 and n_tune >= 0, got {n_fit} and {n_tune}")
    paths: dict[str, list] = {str(r): [] for r in regions}
    shoulders: dict[str, np.ndarray] = {}
    info: dict[str, Any] = {"train_variants": variants, "training_queries": {}, "tuning_queries": {}}
    info.update(screening={}, successes={}, trials={}, query_endpoints=[])
    tuning: list[tuple[str, int, Query]] = []
    for variant in variants:
        for region in regions:
            key, where = str(region), f"{variant}/{region}"
            world = variant_world(variant, region)
            try:
                found, counts = generate_queries(
                    world, region, variant, n_fit + n_tune, int(o["query_seed"]), float(o["gen_time_limit"])
                )
                fit, tune, ok, trials = [], [], 0, 0
                for k, (q, problem) in enumerate(found):
                    shoulders[key] = 0.5 * (np.asarray(problem.lower) + np.asarray(problem.upper))
                    is_tune = len(tune) < n_tune
                    runs = 1 if is_tune else int(o["runs"])
                    trials += 0 if is_tune else runs
                    # one query per call: whether the next query tunes or is fitted depends on this one's result
                    done = run_trials(
                        {REFERENCE: fixed(planner)},
                        {k: fixed(problem)},
                        runs,
                        budget=budget,
                        seed=int(o["seed"]),
                        region=region,
                        collect=reference_path,
                    )
                    found_paths = [t.collected for t in done if t.collected is not None]
                    solved = bool(found_paths)
                    if not is_tune:
                        ok += len(found_paths)
                        paths[key] += found_paths
                    info["query_endpoints"].append(list(endpoint_key(q)))  # fitted or not: never a test query
                    if not solved:
                        counts["reference_failed"] += 1
                    elif is_tune:
                        tune.append(q.name)
                        tuning.append((variant, region, q))
                    else:
                        fit.append(q.name)
            finally:
                world.close()
            info["training_queries"][where] = fit
            info["tuning_queries"][where] = tune
            info["screening"][where] = dict(counts)
            info["successes"][where] = ok
            info["trials"][where] = trials
            log.info("%s: %d fitted queries (%d/%d reference paths), %d tuning", where, len(fit), ok, trials, len(tune))
    return paths, shoulders, info, tuning


def _capped_time(outcome: Any, limit: float) -> float:
    res = outcome.result
    return float(res.first_solution_time_s) if outcome.success and res is not None else float(limit)


def tune_lam(
    model: SamplerModel, tuning: Sequence[tuple[str, int, Query]], o: dict[str, Any]
) -> tuple[float, dict[str, Any]]:
    """Choose λ on the tuning queries (see the module doc); returns ``(λ, per-candidate scores)``."""
    lams = sorted({float(x) for x in o["tune_lams"]})
    if not lams or any(not 0.0 < x <= 1.0 for x in lams):
        raise ConfigError(f"tune_lams must be values in (0, 1], got {o['tune_lams']}")
    if not tuning:
        log.warning("no tuning queries: λ = %s (the smallest candidate)", lams[0])
        return lams[0], {}
    limit = float(o["tune_time_limit"])
    budget = Budget(time_limit=limit, stop_at_first=True)
    candidates: dict[str, Planner] = {"uniform": get_planner_class("rrt_star_connect")()}
    for lam in lams:
        planner = LearnedSamplerRRTConnect(lam=lam)
        planner._model = model  # the model being trained (not yet written)
        candidates[f"{lam:g}"] = planner
    scores: dict[str, dict[str, float]] = {k: {"successes": 0, "total_time_s": 0.0} for k in candidates}
    for variant, region, q in tuning:
        world = variant_world(variant, region)
        try:
            problem = PlanningProblem(world, q, "task")
            for name, planner in candidates.items():  # candidate → run, as the committed λ choices were made
                done = run_trials(
                    {name: fixed(planner)},
                    # The query slot 1000 + id: a tuning query's id (its generation index) already seeded its
                    # one reference run in collect_variant_paths; the offset keeps the tuning trials off that
                    # random stream (ids stay far below 1000: n_train + n_tune queries per world).
                    {1000 + q.id: fixed(problem)},
                    int(o["tune_seeds"]),
                    budget=budget,
                    seed=int(o["seed"]),
                    region=region,
                )
                for trial in done:
                    scores[name]["successes"] += int(trial.outcome.success)
                    scores[name]["total_time_s"] += _capped_time(trial.outcome, limit)
        finally:
            world.close()

    def succ(lam: float) -> float:
        return scores[f"{lam:g}"]["successes"]

    def total(lam: float) -> float:
        return scores[f"{lam:g}"]["total_time_s"]

    meets = [lam for lam in lams if succ(lam) >= scores["uniform"]["successes"]]
    if meets:  # at least uniform's successes: the time decides
        best = min(meets, key=lambda lam: (total(lam), lam))
    else:
        best = min(lams, key=lambda lam: (-succ(lam), total(lam), lam))
    log.info("λ = %s chosen on %d tuning queries: %s", best, len(tuning), scores)
    return best, {k: {kk: round(v, 4) for kk, v in s.items()} for k, s in scores.items()}
