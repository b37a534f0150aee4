"""Reproduce the figures of docs/twin.md: ``python docs/twin_figures.py registration|search|test-b|fig8b``."""

from __future__ import annotations

import logging
import sys

from towerbench.queries.named import get_named_query, load_named_queries
from towerbench.twin.cli import simulate_registration
from towerbench.twin.plots import FIG8B_PLANNERS, FIG8B_RUNS, fig8b_runs, minima_table, plot_manipulability
from towerbench.world import World


def registration_table(regions: tuple[int, ...] = (1, 2, 3), seeds: tuple[int, ...] = (0, 1, 2)) -> None:
    """The registration table (markdown) over regions and seeds."""
    print(
        "| Region | Seed | Scan points | RMSE before (mm) | After PL-ICP (mm) | After per-member refinement (mm) "
        "| Sensor-noise floor (mm) | Pose error at shoulder (mm / °) | Noise-free RMSE to the corrected twin (mm) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for r in regions:
        for seed in seeds:
            s = simulate_registration(r, seed=seed).summary()
            print(
                f"| {r} | {seed} | {s['points']} | {s['rmse_before_mm']:.2f} | {s['rmse_after_mm']:.3f} "
                f"| {s['rmse_refined_mm']:.3f} | {s['noise_floor_mm']:.3f} "
                f"| {s['translation_error_mm']:.2f} / {s['rotation_error_deg']:.3f} "
                f"| {s['clean_rmse_refined_mm']:.3f} |",
                flush=True,
            )


def search(top: int = 4, runs: tuple[int, ...] = (0, 1, 2, 3, 4)) -> None:
    """The Test B search: every candidate with a leg-blocked straight line, then the separation of the best kept.

    Prints one markdown row per evaluated candidate (kept first, lowest shortest-route minimum first), then,
    for the first ``top`` kept ones, each baseline's dense-path minimum per run (2 s, default stop rules; base
    seed 0, the candidate's query id 0) and in how many runs at least one baseline dips below 0.05 C_MAX.
    Test B is the first kept candidate that separates in at least 4 of 5 runs (``towerbench.queries.named.TEST_B``).
    """
    from towerbench.queries.named_search import BASELINES, path_minima, search_test_b, separates

    with World(1) as world:
        results = search_test_b(world)
        keys = (
            "elevation_deg",
            "yaw_deg",
            "dz",
            "along",
            "off",
            "branch",
            "shortest_min",
            "shortest_detour",
            "shortest_factor",
            "aware_min",
            "aware_detour",
            "kept",
        )
        print("| " + " | ".join(keys) + " |")
        print("|" + "---:|" * len(keys))
        for r in results:
            s = r.summary()
            print("| " + " | ".join(str(s.get(k, "—")) for k in keys) + " |", flush=True)
        for r in [r for r in results if r.kept][:top]:
            mins = path_minima(world, r.query, BASELINES, runs)
            sep = separates(mins)
            print(f"\n{r.candidate}: separates in {sum(sep)} of {len(sep)} runs")
            for name, vals in mins.items():
                print(f"  {name}: " + ", ".join("fail" if v is None else f"{v:.3f}" for v in vals), flush=True)


def test_b_facts() -> None:
    """Test B as stored: endpoints, blocked straight line, the shortest and the manipulability-aware routes at their
    least manipulable configuration (joint values and the three factors), and the same query in joint space."""
    import numpy as np

    from towerbench import robot as rb
    from towerbench.problem import PlanningProblem
    from towerbench.queries.named_search import (
        ManipulabilityAwareProblem,
        blocking_members,
        route_profile,
        shortest_route,
    )

    q = get_named_query("test_b")
    with World(1) as world:
        p = PlanningProblem(world, q, q.difficulty["space"])
        ends = [p.manipulability(j) / rb.C_MAX for j in (q.start_joints, q.goal_joints)]
        clear = [world.clearance(j) * 1e3 for j in (q.start_joints, q.goal_joints)]
        print(
            f"branch {q.branch}; endpoints C/C_MAX {ends[0]:.3f}, {ends[1]:.3f}; clearance {clear[0]:.1f}, "
            f"{clear[1]:.1f} mm; straight line free: {q.straight_line_free}; it runs into "
            f"{sorted(blocking_members(PlanningProblem(world, q, 'task', collision='exact')))}"
        )
        print(f"difficulty: {q.difficulty}")
        for name, route in (("shortest", shortest_route(p)), ("aware", shortest_route(ManipulabilityAwareProblem(p)))):
            prof = route_profile(p, route)
            dense = p.manipulability_batch(p.path_joints(route)) / rb.C_MAX
            rho, s_elbow, s_wrist = prof.factors
            print(
                f"{name} route: {len(route)} waypoints, {prof.length * 100:.2f} cm, executable {prof.executable}, "
                f"min C/C_MAX {prof.min_fraction:.4f} at q = {np.round(prof.argmin_joints, 4).tolist()} rad "
                f"(rho {rho * 100:.2f} cm, sin(elbow) {s_elbow:.3f}, |sin θ5| {s_wrist:.4f}: "
                f"{prof.limiting_factor}); "
                f"{np.mean(dense < 0.05) * 100:.0f} % of its {len(dense)} dense configurations below 0.05"
            )
        pj = PlanningProblem(world, q, "joint")
        chord = pj.edge_joints(pj.start, pj.goal)
        print(
            f"joint space: straight line free {pj.is_motion_valid(pj.start, pj.goal)}, min C/C_MAX along it "
            f"{np.min(pj.manipulability_batch(chord)) / rb.C_MAX:.3f}"
        )


def fig8b(out_dir: str = "docs/img") -> None:
    """Fig. 8b (manipulability along each planner's path, run 0) and the minima table over runs, both tests.

    The trials are the leaderboard's named sweep's (base seed 0, region 1, the query's place in the named file,
    runs 0-4), so the deterministic planners' rows match its records.
    """
    order = list(load_named_queries())
    with World(1) as world:
        for name in ("test_a", "test_b"):
            runs = fig8b_runs(
                get_named_query(name), FIG8B_PLANNERS, FIG8B_RUNS, world=world, query_index=order.index(name)
            )
            title = f"Test {name[-1].upper()}: manipulability along the path (run 0)"
            plot_manipulability(
                {p: c[0] for p, c in runs.items() if c[0] is not None},
                f"{out_dir}/{name}_manipulability.png",
                title=title,
            )
            print(f"\n{name}\n")
            print(minima_table(runs), flush=True)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    {"registration": registration_table, "search": search, "test-b": test_b_facts, "fig8b": fig8b}[sys.argv[1]]()
