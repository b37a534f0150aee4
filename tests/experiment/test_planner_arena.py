"""Planner Arena per problem: one OMPL experiment per (region, space, query), periodic progress, one unit per
quantity, memory measured — loaded with Planner Arena's own loader (plannerarena 1.0.1) where it imports."""

from __future__ import annotations

import mmap
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from towerbench.experiment import trial
from towerbench.experiment.ompl_log import PROGRESS_INTERVAL_S, periodic_progress, write_logs


def record(planner: str, query: int, run: int, cost_cm: float, **kw: Any) -> dict[str, Any]:
    rec = {
        "planner": planner,
        "planner_params": {},
        "region": 2,
        "query": query,
        "query_name": f"r2_q{query}",
        "query_hash": f"h{query}",
        "space": "task",
        "seed": 0,
        "trial_seed": 100 * query + run,
        "run": run,
        "executable": True,
        "status": "exact",
        "time_s": 0.2 + 0.05 * run,
        "first_solution_time_s": 0.05,
        "cost_cm": cost_cm,
        "joint_length_rad": 1.0,
        "smoothness": 0.1,
        "min_manipulability": 0.01,
        "mean_manipulability": 0.02,
        "min_clearance_m": 0.01,
        "collision_checks": 100,
        "motion_checks": 10,
        "iterations": 5,
        "tree_sizes": [3, 4],
        "joint_path": [[0.0] * 6] * 2,
        "ee_path": [[0.0, 0.0, 0.0], [cost_cm / 100.0, 0.0, 0.0]],
        # improvements in the planning space's units (task: m of tool travel), as the planners report
        "progress": [[0.05, cost_cm / 100.0 * 1.5], [0.12, cost_cm / 100.0]],
        "memory_mb": 3.0 + run,
    }
    rec.update(kw)
    return rec


def to_db(logs: list[Path], db: Path) -> Path:
    exe = shutil.which("ompl_benchmark_statistics", path=str(Path(sys.executable).parent))
    cmd = [exe] if exe else [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]
    subprocess.run([*cmd, *map(str, logs), "-d", str(db)], check=True, capture_output=True, text=True)
    return db


@pytest.fixture(scope="module")
def database(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """Two jobs (planners), as a sweep writes them, each logging queries 0 and 3 of region 2."""
    root = tmp_path_factory.mktemp("arena")
    logs: list[Path] = []
    for planner, scale in (("bbirrt", 1.0), ("ompl_rrt_connect", 1.3)):
        # query 3 is a long problem (~5 m), query 0 a short one (~0.5 m): pooled, their costs would mix
        recs = [record(planner, q, r, scale * (50.0 if q == 0 else 500.0)) for q in (0, 3) for r in range(3)]
        logs += write_logs(
            root / planner / "ompl_benchmark",
            recs,
            experiment="towerbench-region2-task",
            properties={"base seed": ("INTEGER", 0)},
            time_limit=1.0,
            version="towerbench version 0.1.0",
        )
    return to_db(logs, root / "arena.db"), logs


def test_one_log_per_problem_and_stale_logs_go(tmp_path: Path) -> None:
    out = tmp_path / "ompl_benchmark"
    first = write_logs(out, [record("bbirrt", q, 0, 50.0) for q in (0, 1, 2)], experiment="e r2")
    assert [p.name for p in first] == ["e_r2-q0.log", "e_r2-q1.log", "e_r2-q2.log"]
    again = write_logs(out, [record("bbirrt", 1, 0, 50.0)], experiment="e r2")  # a rewrite with one query
    assert sorted(p.name for p in out.iterdir()) == [p.name for p in again] == ["e_r2-q1.log"]
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temporary directory left


def test_planner_arena_shows_one_problem_with_only_its_runs(database: tuple[Path, list[Path]]) -> None:
    db, _ = database
    pa = pytest.importorskip("plannerarena.database", reason="plannerarena 1.0.1 not installed")
    import polars as pl  # plannerarena's dependency

    data = pa.load_database(str(db))
    assert data["problem_names"] == ["towerbench-region2-task-q0", "towerbench-region2-task-q3"]
    assert {"region", "space", "query", "queryname", "queryhash"} <= set(data["parameters"])
    runs = data["runs"]
    # what Planner Arena's performance page plots for one problem: the runs of that experiment name
    one = runs.filter(runs["experiment"] == "towerbench-region2-task-q3")
    assert one.height == 6 and set(one["query"].to_list()) == {3}
    assert sorted(set(one["planner"].cast(str).to_list())) == ["bbirrt", "ompl_rrt_connect"]
    # one unit per quantity: run cost (m) is the tool path, on the same scale as the progress best cost (m)
    assert sorted(set(one["cost"].to_list())) == pytest.approx([5.0, 6.5])
    prog = data["progress"].join(one.select(["id", "planner"]), left_on="runid", right_on="id")
    final = prog.sort("time").group_by("runid").agg(pl.col("best cost").last())
    assert sorted(set(final["best cost"].to_list())) == pytest.approx([5.0, 6.5])
    assert set(one["memory"].to_list()) == {3.0, 4.0, 5.0}


def test_progress_rows_are_periodic(database: tuple[Path, list[Path]]) -> None:
    db, _ = database
    with sqlite3.connect(db) as con:  # the SQL Planner Arena's loader runs (SELECT * from progress)
        rows = con.execute(
            "SELECT p.runid, p.time, p.best_cost, r.time FROM progress p JOIN runs r ON p.runid = r.id "
            "ORDER BY p.runid, p.time"
        ).fetchall()
        n_runs = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    by_run: dict[int, list[tuple[float, float | None, float]]] = {}
    for runid, t, c, run_time in rows:
        by_run.setdefault(runid, []).append((t, c, run_time))
    assert len(by_run) == n_runs == 12
    for samples in by_run.values():
        times = np.array([t for t, _, _ in samples])
        assert np.allclose(np.diff(times), PROGRESS_INTERVAL_S) and times[0] == pytest.approx(PROGRESS_INTERVAL_S)
        assert times[-1] <= samples[0][2] + 1e-9  # no sample after the run ended
        costs = [c for t, c, _ in samples]
        assert all(c is None for t, c, _ in samples if t < 0.05 - 1e-9)  # before the first solution
        known = [c for c in costs if c is not None]
        assert known == sorted(known, reverse=True) and len(set(known)) == 2  # best so far, two improvements


def test_periodic_progress_sampling() -> None:
    got = periodic_progress([[0.031, 2.0], [0.011, 3.0], [0.05, 2.5]], time_s=0.054, interval=0.01)
    assert got == [(0.01, None), (0.02, 3.0), (0.03, 3.0), (0.04, 2.0), (0.05, 2.0)]
    assert periodic_progress([], time_s=0.03, interval=0.01) == [(0.01, None), (0.02, None), (0.03, None)]
    assert periodic_progress([[0.001, 1.0]], time_s=0.005) == []  # shorter than one interval: no sample
    with pytest.raises(ValueError, match="interval"):
        periodic_progress([], 1.0, interval=0.0)


def test_memory_is_the_peak_increase_over_the_call() -> None:
    mark = trial._memory_mark()
    if mark[0] != "hwm":
        pytest.skip("this kernel does not let a process reset its VmHWM (/proc/self/clear_refs)")
    # 40 MiB of fresh anonymous pages, touched: numpy's allocator may reuse pages already resident after
    # earlier tests freed big arrays, which would not raise the peak
    block = mmap.mmap(-1, 40 * 2**20)
    block.write(b"\1" * len(block))
    block.close()
    peak = trial._memory_mb(mark)
    assert 30.0 <= peak <= 200.0  # freed before the reading: only a peak measure sees it
    assert trial._memory_mb(trial._memory_mark()) < 30.0  # a fresh mark does not carry the old peak


def test_planner_arena_progress_plot_draws(tmp_path: Path) -> None:
    """Planner Arena's progress page smooths ``best cost`` over time with loess (span 0.1); the periodic
    samples give it a grid to fit (event rows, a few per run, made it fail on small databases)."""
    pa = pytest.importorskip("plannerarena.database", reason="plannerarena 1.0.1 not installed")
    p9 = pytest.importorskip("plotnine")
    recs = [record(p, 0, r, 50.0, time_s=1.0 + 0.1 * r) for p in ("bbirrt", "ompl_rrt_connect") for r in range(2)]
    data = pa.load_database(str(to_db(write_logs(tmp_path / "o", recs, experiment="e"), tmp_path / "p.db")))
    df = data["progress"].join(data["runs"].select(["id", "planner"]), left_on="runid", right_on="id")
    # the plot of plannerarena/progress.py, as the app builds it
    plot = p9.ggplot(df, p9.aes(x="time", y="best cost", color="planner", fill="planner")) + p9.geom_smooth(
        na_rm=True, method="loess", span=0.1, se=False
    )
    plot.draw()
