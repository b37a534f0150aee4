"""``towerbench perf``: cost and agreement of the fast collision checker against the exact one.

Usage: ``towerbench perf [n=34000] [uniform=5000] [edges=200] [regions=3,2,1] [seed=0] [full=true]
[planners=bbirrt,rrt_star_connect,ompl_rrt_connect,...] [planner_seeds=3] [planner_time=2.0] [exact=true]``.

Tables (one section function each, so planner timings can be added alongside):

1. :func:`section_check_cost` — median µs per configuration (fast batched, fast single, exact) and per
   edge (joint-space edges at the planning resolution, early exit) on each region.
   :func:`section_task_edges` — the planners' own motion checks: task-space edges of one steering step,
   fast vs exact backend, with the samples the chord bound needs against the global bound.
2. :func:`section_agreement` — over ``n`` near-surface configurations per region (exact labels from
   bisection between free and colliding configurations): false-free count (must be 0) and false-collision
   rate; the same over a uniform sample. The exact checker costs ~150-300 µs/config here, so the default
   ``n=34000`` per region (≥ 100,000 over the three regions) takes a few minutes.
3. :func:`section_scaling` — fast-checker build time and µs/config against the number of primitives
   (regions 3, 2, 1 and the whole tower).
4. :func:`section_planners` — planners side by side with the same (fast) checker on every query of each
   region: median total and first-solution time, success, cost and cost relative to A*; bbirrt again
   with the exact checker (no cost regression from the fast one).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import TextIO

import numpy as np

from towerbench import robot as rb
from towerbench import tower as tw
from towerbench.args import parse_overrides
from towerbench.collision import FastChecker, SceneData
from towerbench.collision.order import bisection_order
from towerbench.errors import ConfigError
from towerbench.experiment.trial import run_trials, warm_up
from towerbench.problem import DEFAULT_MAX_SWEEP, joint_sweep_radii
from towerbench.types import BoolArray, FloatArray
from towerbench.world import World

DEFAULTS: dict[str, object] = {
    "n": 34000,
    "uniform": 5000,
    "edges": 200,
    "regions": "3,2,1",
    "seed": 0,
    "full": True,
    "planners": "bbirrt,rrt_star_connect,ompl_rrt_connect,ompl_rrt_star,ompl_bit_star,a_star",
    "planner_seeds": 3,
    "planner_time": 2.0,
    "exact": True,
}


def uniform_configs(rng: np.random.Generator, n: int) -> FloatArray:
    """``n`` configurations uniform inside the joint limits."""
    return rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(n, 6))


def near_surface_configs(
    world: World, n: int, rng: np.random.Generator, steps: int = 12, skip: int = 3
) -> tuple[FloatArray, BoolArray]:
    """Configurations near collision boundaries, labelled by the exact checker.

    Pairs of uniform configurations with different exact labels are bisected ``steps`` times; every
    midpoint after the first ``skip`` is kept (the last ones lie within ~1 mm of arm motion of the
    boundary, tower or self-collision).

    Returns:
        ``(qs (n, 6), exact_in_collision (n,))``.
    """
    qs: list[FloatArray] = []
    labels: list[bool] = []
    while len(qs) < n:
        a, b = uniform_configs(rng, 2)
        ca, cb = world.in_collision(a), world.in_collision(b)
        if ca == cb:
            continue
        free, coll = (b, a) if ca else (a, b)
        for k in range(steps):
            m = 0.5 * (free + coll)
            c = world.in_collision(m)
            if k >= skip:
                qs.append(m)
                labels.append(c)
            if c:
                coll = m
            else:
                free = m
    return np.array(qs[:n]), np.array(labels[:n], dtype=bool)


def random_edges(world: World, rng: np.random.Generator, n: int, step: float = 0.3) -> list[FloatArray]:
    """``n`` joint-space edges from exact-free starts, ``step`` rad long, at the planning resolution."""
    radii = joint_sweep_radii()
    edges = []
    while len(edges) < n:
        a = uniform_configs(rng, 1)[0]
        if world.in_collision(a):
            continue
        d = rng.normal(size=6)
        b = np.clip(a + step * d / np.linalg.norm(d), rb.JOINT_LOWER, rb.JOINT_UPPER)
        k = max(1, int(np.ceil(float(np.abs(b - a) @ radii) / DEFAULT_MAX_SWEEP)))
        edges.append(a + np.linspace(0.0, 1.0, k + 1)[:, None] * (b - a))
    return edges


def _median_us(fn: Callable[[], object], count: int, repeats: int = 5) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)) / count * 1e6


def _exact_edge_free(world: World, qs: FloatArray) -> bool:
    return not any(world.in_collision(qs[i]) for i in bisection_order(len(qs)))


def section_check_cost(
    worlds: dict[int, World],
    checkers: dict[int, FastChecker],
    rng: np.random.Generator,
    n_edges: int,
    out: TextIO,
) -> dict[int, dict[str, float]]:
    """Table 1: per-config and per-edge check cost, fast vs exact (medians, µs)."""
    rows = {}
    print("\n## Check cost (median µs; uniform configs; edges at 2.5 mm max sweep, early exit)", file=out)
    print(
        f"{'region':>6} {'prims':>5} {'fast batch':>10} {'fast single':>11} {'exact':>8} {'speedup':>7}"
        f" {'edge fast':>9} {'edge exact':>10} {'cfg/edge':>8}",
        file=out,
    )
    for rid, w in worlds.items():
        fc = checkers[rid]
        qs = uniform_configs(rng, 4000)
        batch = _median_us(lambda qs=qs, fc=fc: fc.in_collision_batch(qs), len(qs))
        single = _median_us(lambda qs=qs, fc=fc: [fc.in_collision(q) for q in qs[:1000]], 1000)
        exact = _median_us(lambda qs=qs, w=w: [w.in_collision(q) for q in qs[:300]], 300, repeats=3)
        edges = random_edges(w, rng, n_edges)
        e_fast = np.median([_median_us(lambda e=e, fc=fc: fc.edge_free(e), 1, repeats=3) for e in edges])
        e_exact = np.median(
            [_median_us(lambda e=e, w=w: _exact_edge_free(w, e), 1, repeats=1) for e in edges[: max(1, n_edges // 4)]]
        )
        cfg = float(np.median([len(e) for e in edges]))
        rows[rid] = {
            "batch_us": batch,
            "single_us": single,
            "exact_us": exact,
            "edge_fast_us": e_fast,
            "edge_exact_us": e_exact,
            "configs_per_edge": cfg,
        }
        print(
            f"{rid:>6} {fc.n_primitives:>5} {batch:>10.2f} {single:>11.2f} {exact:>8.1f} {exact / batch:>7.0f}"
            f" {e_fast:>9.1f} {e_exact:>10.0f} {cfg:>8.0f}",
            file=out,
        )
    return rows


def section_task_edges(worlds: dict[int, World], rng: np.random.Generator, n_edges: int, out: TextIO) -> None:
    """Task-space motion checks as the planners issue them: edges of one steering step (5 % of the bounds'
    diagonal) from valid tool-tip states, in random directions (median µs per ``is_motion_valid``)."""
    from towerbench.problem import make_problem

    print(
        "\n## Task-space motion checks (one steering step; median µs per is_motion_valid, all edges;"
        " samples per free edge)",
        file=out,
    )
    print(
        f"{'region':>6} {'step cm':>7} {'free %':>6} {'fast':>8} {'exact':>9} {'samples':>7} {'global bound':>12}",
        file=out,
    )
    for rid, w in worlds.items():
        fast = make_problem(rid, 0, world=w, collision="fast")
        exact = make_problem(rid, 0, world=w, collision="exact")
        step = 0.05 * float(np.linalg.norm(fast.upper - fast.lower))
        edges = []
        while len(edges) < n_edges:
            a = fast.sample(rng)
            if not fast.is_valid(a):
                continue
            d = rng.normal(size=3)
            edges.append((a, a + step * d / np.linalg.norm(d)))
        t_fast = [_median_us(lambda e=e, p=fast: p.is_motion_valid(*e), 1, repeats=3) for e in edges]
        t_exact = [
            _median_us(lambda e=e, p=exact: p.is_motion_valid(*e), 1, repeats=1) for e in edges[: max(1, n_edges // 4)]
        ]
        free = [e for e in edges if fast.is_motion_valid(*e)]
        samples, glob = [], []
        for a, b in free:
            qs = fast.edge_joints(a, b)
            samples.append(len(qs))
            # what the global bound would need at least: its per-step splits of the same samples
            glob.append(1 + int(np.ceil(fast.sweep(np.diff(qs, axis=0)) / fast.max_sweep).sum()))
        print(
            f"{rid:>6} {100 * step:>7.1f} {100 * len(free) / len(edges):>6.0f} {np.median(t_fast):>8.1f}"
            f" {np.median(t_exact):>9.0f} {np.median(samples) if samples else float('nan'):>7.0f}"
            f" {f'>= {np.median(glob):.0f}' if glob else 'n/a':>12}",
            file=out,
        )


def section_agreement(
    worlds: dict[int, World],
    checkers: dict[int, FastChecker],
    rng: np.random.Generator,
    n: int,
    n_uniform: int,
    out: TextIO,
) -> dict[int, dict[str, float]]:
    """Table 2: false-free count and false-collision rate against the exact checker."""
    rows = {}
    print(
        f"\n## Agreement with the exact checker ({n} near-surface + {n_uniform} uniform configs per region)", file=out
    )
    print(
        f"{'region':>6} {'near: coll':>10} {'false free':>10} {'false coll %':>12}"
        f" {'uniform: coll':>13} {'false free':>10} {'false coll %':>12}",
        file=out,
    )
    for rid, w in worlds.items():
        fc = checkers[rid]
        qs, ex = near_surface_configs(w, n, rng)
        fa = fc.in_collision_batch(qs)
        qu = uniform_configs(rng, n_uniform)
        eu = w.in_collision_batch(qu)
        fu = fc.in_collision_batch(qu)
        row = {
            "near_n": float(len(qs)),
            "near_exact_coll": float(ex.mean()),
            "near_false_free": float(np.sum(ex & ~fa)),
            "near_false_coll": float(np.sum(fa & ~ex) / max(1, np.sum(~ex))),
            "uniform_exact_coll": float(eu.mean()),
            "uniform_false_free": float(np.sum(eu & ~fu)),
            "uniform_false_coll": float(np.sum(fu & ~eu) / max(1, len(qu))),
        }
        rows[rid] = row
        print(
            f"{rid:>6} {row['near_exact_coll']:>10.3f} {int(row['near_false_free']):>10d}"
            f" {100 * row['near_false_coll']:>12.2f} {row['uniform_exact_coll']:>13.3f}"
            f" {int(row['uniform_false_free']):>10d} {100 * row['uniform_false_coll']:>12.2f}",
            file=out,
        )
    print("(near: false coll % of the exact-free near-surface configs; uniform: % of all configs)", file=out)
    return rows


def section_scaling(scenes: dict[str, SceneData], rng: np.random.Generator, out: TextIO) -> dict[str, dict[str, float]]:
    """Table 3: fast-checker build time and cost against the number of tower primitives."""
    rows = {}
    print("\n## Scaling with the number of tower primitives (fast checker, uniform configs)", file=out)
    print(f"{'scene':>10} {'prims':>6} {'build s':>8} {'µs/config':>10} {'grid entries':>12}", file=out)
    qs = uniform_configs(rng, 4000)
    for name, scene in scenes.items():
        t = time.perf_counter()
        fc = FastChecker(scene)
        build = time.perf_counter() - t
        us = _median_us(lambda fc=fc: fc.in_collision_batch(qs), len(qs))
        rows[name] = {"primitives": float(fc.n_primitives), "build_s": build, "us": us}
        print(f"{name:>10} {fc.n_primitives:>6d} {build:>8.3f} {us:>10.2f} {fc.grid_entries:>12d}", file=out)
    return rows


def _planner_trials(
    world: World, name: str, queries: list[object], seeds: int, time_limit: float, collision: str
) -> dict[str, float]:
    """Every query × seed through the one producer (the same seeds, timing and budget as ``towerbench run``).

    Trials of OMPL planners run in a fresh process each (``isolate_trials``), as in ``towerbench run``.
    """
    from towerbench.planner import Budget, make_planner
    from towerbench.problem import PlanningProblem

    def problem_of(q: object) -> Callable[[], PlanningProblem]:
        return lambda: PlanningProblem(world, q, "task", collision=collision)  # type: ignore[arg-type]

    times, first, costs, ok = [], [], [], []
    trials = run_trials(
        {name: lambda: make_planner(name)},
        {q.id: problem_of(q) for q in queries},  # type: ignore[attr-defined]
        seeds,
        budget=Budget(time_limit=time_limit),
        seed=0,
        region=world.region.id,
    )
    for trial in trials:
        out, res = trial.outcome, trial.outcome.result
        times.append(out.time_s)
        ok.append(out.success)
        if out.success and res is not None:
            first.append(res.first_solution_time_s if res.first_solution_time_s is not None else res.time_s)
            costs.append(100.0 * float(np.linalg.norm(np.diff(res.path, axis=0), axis=1).sum()))
    return {
        "time_ms": 1000 * float(np.median(times)),
        "first_ms": 1000 * float(np.median(first)) if first else float("nan"),
        "success": 100.0 * float(np.mean(ok)),
        "cost_cm": float(np.mean(costs)) if costs else float("nan"),
    }


def section_planners(
    worlds: dict[int, World], names: list[str], seeds: int, time_limit: float, exact: bool, out: TextIO
) -> dict[tuple[int, str, str], dict[str, float]]:
    """Table 4: planners side by side with the same checker, every query of each region.

    Median total time and median time to first solution (ms), success (%), mean tool-tip cost (cm),
    and the cost relative to A* on the same queries. With ``exact``, bbirrt is also run with the exact
    checker to show that the fast checker costs nothing in path quality.
    """
    from towerbench.queries.model import load_queries

    rows: dict[tuple[int, str, str], dict[str, float]] = {}
    print(f"\n## Planners, task space, budget {time_limit:g} s, {seeds} seed(s) per query", file=out)
    print(
        f"{'region':>6} {'planner':>18} {'checker':>7} {'time ms':>9} {'first ms':>9} {'SR %':>6} "
        f"{'cost cm':>8} {'vs A*':>6}",
        file=out,
    )
    for r, world in worlds.items():
        queries = load_queries(r)
        runs = [(n, "fast") for n in names] + ([("bbirrt", "exact")] if exact else [])
        region_rows = {(n, c): _planner_trials(world, n, queries, seeds, time_limit, c) for n, c in runs}
        ref = region_rows.get(("a_star", "fast"), {}).get("cost_cm", float("nan"))
        for (n, c), row in region_rows.items():
            row["vs_a_star"] = row["cost_cm"] / ref if ref == ref else float("nan")
            rows[(r, n, c)] = row
            print(
                f"{r:>6} {n:>18} {c:>7} {row['time_ms']:>9.1f} {row['first_ms']:>9.1f} {row['success']:>6.1f} "
                f"{row['cost_cm']:>8.2f} {row['vs_a_star']:>6.3f}",
                file=out,
            )
    return rows


def perf_main(argv: Sequence[str], out: TextIO | None = None) -> int:
    """Run the benchmark; returns 0, or 1 if any false-free answer was found."""
    out = sys.stdout if out is None else out
    opts = parse_overrides(argv, DEFAULTS, command="perf")
    n, n_uniform, n_edges, seed = int(opts["n"]), int(opts["uniform"]), int(opts["edges"]), int(opts["seed"])
    try:
        region_ids = [int(r) for r in str(opts["regions"]).split(",") if r]
    except ValueError as err:
        raise ConfigError(f"perf: regions must be comma-separated region ids, got {opts['regions']!r}") from err
    rng = np.random.default_rng(seed)
    compile_s = warm_up()  # no kernel compiles inside a timed section
    worlds = {r: World(r) for r in region_ids}
    try:
        t = time.perf_counter()
        checkers = {r: FastChecker(w) for r, w in worlds.items()}
        for fc in checkers.values():
            fc.in_collision(rb.HOME_Q)
        sp = next(iter(checkers.values())).spheres
        print(
            f"# towerbench perf (seed {seed}); fast checker: {len(sp.radii)} spheres {sp.counts()}, "
            f"max inflation {sp.max_inflation * 1000:.1f} mm; kernels warmed in {compile_s:.2f} s; "
            f"build+first call {time.perf_counter() - t:.2f} s",
            file=out,
        )
        section_check_cost(worlds, checkers, rng, n_edges, out)
        section_task_edges(worlds, rng, max(20, n_edges // 2), out)
        agree = section_agreement(worlds, checkers, rng, n, n_uniform, out)
        scenes = {
            f"region{r}": SceneData(w.primitives, w.base_pose, w.margin, w.self_margin) for r, w in worlds.items()
        }
        if opts["full"]:
            w0 = next(iter(worlds.values()))
            scenes["full tower"] = SceneData(
                tw.generate_tower(tw.default_tower_config()).primitives(), w0.base_pose, w0.margin, w0.self_margin
            )
        section_scaling(scenes, rng, out)
        names = [p for p in str(opts["planners"]).split(",") if p]
        if names:
            section_planners(
                worlds, names, int(opts["planner_seeds"]), float(opts["planner_time"]), bool(opts["exact"]), out
            )
    finally:
        for w in worlds.values():
            w.close()
    bad = sum(row["near_false_free"] + row["uniform_false_free"] for row in agree.values())
    return 1 if bad else 0
