"""Reproduce the figures of docs/twin.md: ``python docs/twin_figures.py registration|fig8b``."""

from __future__ import annotations

import sys

import numpy as np

from towerbench import robot as rb
from towerbench.twin.cli import simulate_registration
from towerbench.twin.named import get_named_query
from towerbench.twin.plots import manipulability_curves, plot_manipulability

FIG8B_PLANNERS = ("bbirrt", "bas_rrt_star_connect", "rrt_star_connect", "ompl_prm_star", "ompl_bit_star",
                  "ompl_rrt_connect")


def registration_table(regions: tuple[int, ...] = (1, 2, 3), seeds: tuple[int, ...] = (0, 1, 2)) -> None:
    """The registration table (markdown) over regions and seeds."""
    print("| Region | Seed | Scan points | RMSE before (mm) | After PL-ICP (mm) | After per-member refinement (mm) "
          "| Sensor-noise floor (mm) | Pose error at shoulder (mm / °) | Noise-free RMSE to the corrected twin (mm) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for r in regions:
        for seed in seeds:
            s = simulate_registration(r, seed=seed).summary()
            print(f"| {r} | {seed} | {s['points']} | {s['rmse_before_mm']:.2f} | {s['rmse_after_mm']:.3f} "
                  f"| {s['rmse_refined_mm']:.3f} | {s['noise_floor_mm']:.3f} "
                  f"| {s['translation_error_mm']:.2f} / {s['rotation_error_deg']:.3f} "
                  f"| {s['clean_rmse_refined_mm']:.3f} |", flush=True)


def fig8b(out_dir: str = "docs/img") -> None:
    """Manipulability along the path for Tests A and B, one line per planner; prints the minima."""
    for name in ("test_a", "test_b"):
        curves = manipulability_curves(get_named_query(name), FIG8B_PLANNERS, region=1, time_limit=2.0, seed=0)
        title = f"Test {name[-1].upper()}: manipulability along the path (seed 0)"
        plot_manipulability(curves, f"{out_dir}/{name}_manipulability.png", title=title)
        for planner, (_, m) in curves.items():
            print(f"{name} {planner}: min C/C_MAX {np.min(m) / rb.C_MAX:.3f}, mean {np.mean(m) / rb.C_MAX:.3f}")


if __name__ == "__main__":
    {"registration": registration_table, "fig8b": fig8b}[sys.argv[1]]()
