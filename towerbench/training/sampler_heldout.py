"""Evaluation of the learned sampler on a held-out tower variant: ``towerbench eval-sampler variant=<name>``.

``towerbench eval-sampler variant=k_bracing model=<variants model> [regions=[1]] [seeds=8] [budgets=[0.25,0.5,1.0]]``
compares ``learned`` (λ from the model's tuning, or ``lam=``) with ``rrt_star_connect`` — the same RRT*
Connect code with uniform sampling — on the variant's *screened* test queries, which no training or tuning
step saw (a different tower, and queries screened like the benchmark's: ``towerbench gen-queries
variant=<name>``, :mod:`towerbench.queries.screening`). The sets are read from the packaged
``assets/queries`` or, if absent there, from ``queries_dir``; ``generate=true`` screens missing ones into
``queries_dir`` first (minutes per query: the oracles decide feasibility).

Both planners run anytime (``refine_iterations=null``: they refine until the largest budget) on the same
paired seeds (:func:`towerbench.experiment.trial.trial_seed`); each trial gives its first-solution time and its
best cost by every matched budget (from its progress trace). The model must not have been trained on the
evaluated variant (checked against its metadata).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench import __version__, stats
from towerbench.errors import AssetError, ConfigError
from towerbench.experiment.trial import TrialOutcome, fixed, run_trials, warm_up
from towerbench.planner import Budget, Planner, get_planner_class
from towerbench.planners.learned import LearnedSamplerRRTConnect, load_model
from towerbench.problem import make_problem
from towerbench.queries.model import Query, load_split, split_file_name
from towerbench.tower.variants import variant_names
from towerbench.world import variant_world

#: ``eval-sampler`` keys of the held-out variant evaluation (merged into ``EVAL_DEFAULTS``).
VARIANT_EVAL_DEFAULTS: dict[str, Any] = {
    "variant": None,  # a held-out tower variant: evaluate on its screened test queries (this module)
    "queries_dir": "leaderboard/rl/queries",  # where the variant's test sets are when not packaged
    "generate": False,  # screen missing variant test sets into queries_dir first (slow: oracles)
    "n_generate": 6,  # queries per generated set
    "max_queries": None,  # first N test queries per region (None: all)
    "budgets": [0.25, 0.5, 1.0],  # matched budgets (s) of the cost comparison; the largest is the run's
}
PLANNERS = ("rrt_star_connect", "learned")


def held_out_queries(region: int, o: dict[str, Any]) -> tuple[list[Query], str]:
    """The variant's screened test queries of ``region`` and where they were read from."""
    variant = str(o["variant"])
    folder = Path(o["queries_dir"])
    try:
        return load_split(region, "test", variant=variant), "assets/queries"
    except AssetError:
        pass
    name = split_file_name(region, "test", variant=variant)
    if not (folder / name).exists() and o["generate"]:
        from towerbench.queries.generator import generate_and_save

        generate_and_save(region, n=int(o["n_generate"]), seed=0, directory=folder, variant=variant)
    return load_split(region, "test", variant=variant, directory=folder), str(folder)


def _check_model(model: Any, variant: str) -> None:
    meta = model.metadata
    trained = list(meta.get("train_variants") or [])
    if variant not in variant_names():
        raise ConfigError(f"unknown tower variant {variant!r}; choose one of {', '.join(variant_names())}")
    if variant in trained:
        raise ConfigError(f"the model was trained on variant {variant!r}: it cannot be evaluated as held out there")
    if not trained:
        raise ConfigError("the model was not trained on tower variants (train-sampler train_variants=[...])")


def endpoint_key(q: Query) -> tuple[float, ...]:
    """A query's start and goal positions rounded to 0.1 mm (how training and test queries are compared)."""
    return tuple(float(x) for x in np.round(np.r_[q.start_position, q.goal_position], 4))


def _cost_by(outcome: TrialOutcome, budget: float) -> float:
    """Best cost found by ``budget`` seconds (``nan`` when none yet, or the trial failed its dense check)."""
    return stats.best_by(outcome.progress, budget) if outcome.success else math.nan


def _t_first(outcome: TrialOutcome) -> float:
    return float(outcome.result.first_solution_time_s) if outcome.success and outcome.result else math.inf


def evaluate_variant(o: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the held-out comparison; returns ``(trials, context)``: ``trials[(region, query id)][planner]``."""
    variant = str(o["variant"])
    model = load_model(o["model"])
    _check_model(model, variant)
    lam = float(o["lam"]) if o["lam"] is not None else float(model.metadata.get("lam", 0.5))
    budgets = sorted({float(b) for b in o["budgets"]})
    if not budgets or budgets[0] <= 0:
        raise ConfigError(f"budgets must be positive seconds, got {o['budgets']}")
    common = {"refine_iterations": None}  # anytime: refine until the budget, both planners alike
    planners: dict[str, Planner] = {
        "rrt_star_connect": get_planner_class("rrt_star_connect")(**common),
        "learned": LearnedSamplerRRTConnect(lam=lam, model=o["model"], **common),
    }
    budget = Budget(time_limit=budgets[-1])
    warm_up()  # compile time is never charged to a trial
    trials: dict[tuple[int, int], dict[str, list[TrialOutcome]]] = {}
    ctx: dict[str, Any] = {"variant": variant, "lam": lam, "budgets": budgets, "model": model, "queries": {}}
    trained = {str(k): v for k, v in model.metadata.get("training_queries", {}).items()}
    seen = {tuple(e) for e in model.metadata.get("query_endpoints", [])}
    for region in [int(r) for r in o["regions"]]:
        queries, source = held_out_queries(region, o)
        if o["max_queries"] is not None:
            queries = queries[: int(o["max_queries"])]
        ctx["queries"][region] = {"source": source, "names": [q.name for q in queries], "ids": [q.id for q in queries]}
        overlap = {endpoint_key(q) for q in queries} & seen
        if overlap:  # a test query that is also a training or tuning one (same start and goal)
            raise ConfigError(f"{len(overlap)} held-out queries of region {region} were used in training or tuning")
        world = variant_world(variant, region)
        try:
            for q in queries:
                problem = make_problem(region, q, "task", world=world)
                per = trials.setdefault((region, q.id), {})
                for name, planner in planners.items():  # query → planner → run, as the committed tables were made
                    done = run_trials(
                        {name: fixed(planner)},
                        {q.id: fixed(problem)},
                        int(o["seeds"]),
                        budget=budget,
                        seed=int(o["seed"]),
                        region=region,
                    )
                    per[name] = [t.outcome for t in done]
        finally:
            world.close()
    ctx["trained_queries"] = trained
    return trials, ctx


def _paired_log_ratios(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """``log(a_i / b_i)`` over the pairs where both are finite and positive (the scale-free paired difference)."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    return np.log(x[keep] / y[keep])


def _pvalue_wilcoxon(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank p of the paired log ratios (``nan`` under 6 pairs or all equal)."""
    d = _paired_log_ratios(a, b)
    if len(d) < 6 or np.all(d == 0):
        return math.nan
    # the one-sample test of the log ratios is the paired test of each log ratio against 0 (same differences)
    return stats.wilcoxon_paired(dict(enumerate(d)), dict.fromkeys(range(len(d)), 0.0)).p


def _median_ratio(a: Sequence[float], b: Sequence[float]) -> float:
    d = _paired_log_ratios(a, b)
    return float(np.exp(np.median(d))) if len(d) else math.nan


def _fisher_less(s_learned: int, s_uniform: int, n: int) -> float:
    """One-sided Fisher exact p that ``learned`` succeeds less often than ``rrt_star_connect`` (n trials each)."""
    from scipy.stats import fisher_exact

    return float(fisher_exact([[s_learned, n - s_learned], [s_uniform, n - s_uniform]], alternative="less").pvalue)


def summarize(outcomes: dict[str, list[TrialOutcome]], budgets: Sequence[float]) -> dict[str, Any]:
    """Per-planner statistics of one group of paired trials, and the paired comparisons."""
    limit = budgets[-1]
    out: dict[str, Any] = {}
    for name in PLANNERS:
        rs = outcomes[name]
        times = [_t_first(r) for r in rs]
        out[name] = {
            "trials": len(rs),
            "successes": sum(r.success for r in rs),
            # failures are +inf (slower than any success), which stats.median would drop
            "median_first_s": statistics.median(times) if rs else math.nan,
            "cost": {b: [_cost_by(r, b) for r in rs] for b in budgets},
            "capped": [min(t, limit) for t in times],
        }
    u, lrn = out["rrt_star_connect"], out["learned"]
    out["p_time"] = _pvalue_wilcoxon(lrn["capped"], u["capped"])
    out["p_less_success"] = _fisher_less(lrn["successes"], u["successes"], u["trials"])
    out["p_cost"] = {b: _pvalue_wilcoxon(lrn["cost"][b], u["cost"][b]) for b in budgets}
    return out


def _f(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if 0 < x < 10**-digits:
        return f"< {10**-digits:.{digits}f}"
    return "> budget" if math.isinf(x) else f"{x:.{digits}f}"


def _p(x: float) -> str:
    """``p = 0.123`` or ``p < 0.001``."""
    text = _f(x)
    return f"p {text}" if text.startswith("<") else f"p = {text}"


def write_variant_table(trials: dict, ctx: dict[str, Any], o: dict[str, Any], argv: Sequence[str], path: Path) -> str:
    """The held-out variant evaluation as Markdown (returns the verdict line)."""
    model, budgets, meta = ctx["model"], ctx["budgets"], ctx["model"].metadata
    fitted = {w: names for w, names in meta.get("training_queries", {}).items()}
    n_frozen = sum(len(v) for w, v in fitted.items() if w.startswith("default/"))
    n_generated = sum(len(v) for v in fitted.values()) - n_frozen
    tuned = meta.get("tuning_queries", {})
    names = {(r, k): n for r, i in ctx["queries"].items() for k, n in zip(i["ids"], i["names"], strict=True)}
    groups = {f"`{names[key]}`": per for key, per in trials.items()}
    pooled = {name: [t for per in trials.values() for t in per[name]] for name in PLANNERS}
    summaries = {k: summarize(v, budgets) for k, v in groups.items()}
    total = summarize(pooled, budgets)
    cmd = " ".join(["towerbench eval-sampler", *argv])
    lines = [
        f"# Learned sampler vs. uniform sampling on a held-out tower variant ({ctx['variant']})",
        "",
        f"`learned` (λ = {ctx['lam']:g}) and `rrt_star_connect` are the same RRT\\* Connect code; only the sampler",
        "differs. Task space, anytime (`refine_iterations=null`, both planners), run budget "
        f"{budgets[-1]:g} s, {o['seeds']} paired seeds per query (both planners get the same seeds).",
        "",
        "**Train** (the model's fit): tower variants "
        + ", ".join(f"`{v}`" for v in meta.get("train_variants", []))
        + f", regions {', '.join(sorted({w.split('/')[1] for w in fitted}))}; "
        + (f"{n_frozen} queries of the benchmark tower's frozen training split and " if n_frozen else "")
        + f"{n_generated} generated queries on the variants (cheap screening: endpoints, blocked straight line,"
        f" solved by the reference `{meta.get('planner')}`); {sum(meta.get('successes', {}).values())} reference"
        " paths fitted.",
        f"**Tune** (λ only): {sum(len(v) for v in tuned.values())} other generated queries of the same variants;"
        f" λ = {meta.get('lam')} chosen from {sorted(k for k in meta.get('lam_tuning', {}) if k != 'uniform')}"
        " (at least uniform's successes, least total first-solution time).",
        f"**Test**: tower variant `{ctx['variant']}` (never trained or tuned on), screened test queries "
        "(benchmark screening: oracle-feasible, difficulty-labelled): "
        + "; ".join(
            f"region {r}: {len(i['names'])} from `{i['source']}/{split_file_name(r, 'test', variant=ctx['variant'])}`"
            for r, i in ctx["queries"].items()
        )
        + ".",
        "",
        f"Model: sha256 `{model.content_hash[:16]}…`, towerbench {__version__}. t_first: median first-solution time",
        "(a failure is slower than any success). Cost: median best task-space path length (m) found by the",
        "budget, over the trials with a solution by then (`solved/trials` beside it). p (t_first): two-sided",
        "Wilcoxon signed-rank test of the paired log time ratios learned / uniform (same query, same seed; a",
        "failure counts the run budget); p (cost): the same on the cost ratios of the pairs both solved by that",
        "budget; p (success lower): one-sided Fisher exact test that `learned` succeeds",
        "less often than uniform (completeness check: p < 0.05 would be a loss). The **all** rows pool the",
        "queries: their medians mix paths of different lengths (and different solved subsets), so the gain is",
        "judged on the paired ratios and their tests (the **all** p values and the paragraph below the table).",
        "",
        "| query | planner | success | median t_first (s) | "
        + " | ".join(f"cost @ {b:g} s" for b in budgets)
        + " | p (t_first) | "
        + " | ".join(f"p (cost @ {b:g} s)" for b in budgets)
        + " | p (success lower) |",
        "|---|---|---|---|" + "---|" * len(budgets) + "---|" + "---|" * len(budgets) + "---|",
    ]
    for key, s in [*summaries.items(), ("**all**", total)]:
        for name in PLANNERS:
            st = s[name]
            costs = [
                f"{_f(stats.median(st['cost'][b]))} ({sum(map(math.isfinite, st['cost'][b]))}/{st['trials']})"
                for b in budgets
            ]
            is_l = name == "learned"
            lines.append(
                f"| {key} | `{name}` | {st['successes']}/{st['trials']} | {_f(st['median_first_s'])} | "
                + " | ".join(costs)
                + f" | {_f(s['p_time']) if is_l else ''} | "
                + " | ".join(_f(s["p_cost"][b]) if is_l else "" for b in budgets)
                + f" | {_f(s['p_less_success']) if is_l else ''} |"
            )
    verdict = _verdict(summaries, total, budgets)
    train_cmd = meta.get("command", "(not recorded in the model)")
    lines += ["", verdict, "", "Produced by (the model, then this table):", "", "```", train_cmd, cmd, "```", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return verdict


def _verdict(summaries: dict[str, Any], total: dict[str, Any], budgets: Sequence[float]) -> str:
    """One paragraph: completeness per query, and the gain (or its absence) over all trials."""
    incomplete = [k for k, s in summaries.items() if s["p_less_success"] < 0.05]
    lines = [
        "**Completeness:** "
        + (
            f"`learned` succeeds significantly less often than uniform on {', '.join(incomplete)}."
            if incomplete
            else "on every held-out query `learned`'s success is not significantly below uniform's "
            "(one-sided Fisher p ≥ 0.05)."
        )
    ]
    u, lrn = total["rrt_star_connect"], total["learned"]
    p = total["p_time"]
    ratio = _median_ratio(lrn["capped"], u["capped"])
    gain_t = (
        f"median paired t_first ratio learned / uniform {_f(ratio, 2)} "
        + ("(significant, " if p < 0.05 else "(not significant, ")
        + f"{_p(p)}; medians {_f(lrn['median_first_s'])} s vs {_f(u['median_first_s'])} s)"
    )
    parts, gains, losses = [], [], []
    if p < 0.05:
        (gains if ratio < 1 else losses).append("time to first solution")
    for b in budgets:
        pc, rc = total["p_cost"][b], _median_ratio(lrn["cost"][b], u["cost"][b])
        n = len(_paired_log_ratios(lrn["cost"][b], u["cost"][b]))
        parts.append(
            f"@ {b:g} s {_f(rc)} ({n} pairs, " + ("significant, " if pc < 0.05 else "not significant, ") + f"{_p(pc)})"
        )
        if pc < 0.05:
            (gains if rc < 1 else losses).append(f"cost @ {b:g} s")
    lines.append(f"**Gain over all trials:** {gain_t}; median paired cost ratio " + ", ".join(parts) + ".")
    if not gains and not losses:
        verdict = "the gain is nil: no significant difference in time to first solution or in cost at a matched budget."
    else:
        verdict = (
            "; ".join(
                x
                for x in (
                    f"`learned` is significantly better in {', '.join(gains)}" if gains else "",
                    f"significantly worse in {', '.join(losses)}" if losses else "",
                )
                if x
            )
            + " (the other entries: no significant difference)."
        )
    lines.append("**Verdict:** " + verdict)  # fmt: skip
    return "\n".join(lines)
