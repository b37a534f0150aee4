"""The OMPL benchmark log writer, checked with OMPL's own parser (``ompl_benchmark_statistics``)."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from towerbench.experiment.ompl_log import RUN_PROPERTIES, STATUS_ENUM, format_log, status_index, write_log


def record(planner: str, query: int, run: int, success: bool, status: str, **kw: object) -> dict:
    rec = {
        "planner": planner,
        "planner_params": {"step": 0.05, "informed": True},
        "region": 2,
        "query": query,
        "space": "task",
        "seed": 0,
        "trial_seed": 1000 + 10 * query + run,
        "run": run,
        "executable": success,
        "status": status,
        "time_s": 1.25 + run,
        "first_solution_time_s": 0.5 if success else None,
        "cost_cm": 80.0 + run if success else None,
        "joint_length_rad": 2.0 if success else None,
        "smoothness": 0.4 if success else None,
        "min_manipulability": 0.03 if success else None,
        "mean_manipulability": 0.05 if success else None,
        "min_clearance_m": 0.006 if success else None,
        "collision_checks": 5000 + run,
        "motion_checks": 300,
        "iterations": 120,
        "tree_sizes": [40, 60],
        "joint_path": [[0.0] * 6] * 3 if success else None,
        "ee_path": [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.3, 0.4, 0.0]] if success else None,
        "progress": [[0.5, 0.9], [0.5, 0.85], [1.0, 0.8]] if success else [],
        "memory_mb": 12.5,
    }
    rec.update(kw)
    return rec


def parse(log: Path, db: Path) -> sqlite3.Connection:
    exe = shutil.which("ompl_benchmark_statistics", path=str(Path(sys.executable).parent))
    cmd = [exe] if exe else [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]
    subprocess.run([*cmd, str(log), "-d", str(db)], check=True, capture_output=True, text=True)
    return sqlite3.connect(db)


@pytest.fixture
def records() -> list[dict]:
    return [
        record("bbirrt", 0, 0, True, "exact"),
        record("bbirrt", 0, 1, False, "timeout"),
        record("bbirrt", 1, 0, False, "invalid_start"),
        record("rrt_star_connect", 0, 0, True, "exact", planner_params={}),
        record("rrt_star_connect", 0, 1, False, "dense_check_failed", planner_params={}, progress=[]),
        record("rrt_star_connect", 1, 0, False, "approximate", planner_params={}),
    ]


def test_ompl_parser_loads_the_log(tmp_path: Path, records: list[dict]) -> None:
    log = write_log(
        tmp_path / "bench.log",
        records,
        experiment="towerbench region2 task",
        properties={"region": ("INTEGER", 2), "space": ("VARCHAR", "task"), "base seed": ("INTEGER", 0)},
        seed=0,
        time_limit=5.0,
        host="testhost",
        cpu="a cpu",
        setup='{"runs": 2}',
        version="towerbench version 0.1.0",
    )
    with parse(log, tmp_path / "b.db") as con:
        exp = con.execute("SELECT name, timelimit, hostname, version, region, space, baseseed, setup FROM experiments")
        assert exp.fetchall() == [
            ("towerbench_region2_task", 5.0, "testhost", "towerbench 0.1.0", 2, "task", 0, '{"runs": 2}\n')
        ]
        cfgs = dict(con.execute("SELECT name, settings FROM plannerConfigs").fetchall())
        assert set(cfgs) == {"bbirrt", "rrt_star_connect"} and "step = 0.05" in cfgs["bbirrt"]
        rows = con.execute(
            "SELECT p.name, r.query, r.run, r.time, r.solved, r.status, r.approximate_solution, r.cost, "
            "r.solution_length, r.collision_checks, r.graph_states, r.min_manipulability, r.trial_seed, r.memory "
            "FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id ORDER BY r.id"
        ).fetchall()
        # cost in m like solution length (the record's cost_cm / 100), memory in MB
        assert rows[0] == ("bbirrt", 0, 0, 1.25, 1, 6, 0, 0.8, pytest.approx(0.7), 5000, 100, 0.03, 1000, 12.5)
        assert rows[1][3:9] == (2.25, 0, 4, 0, None, None)  # a failure has no cost or length (NULL)
        assert [r[5] for r in rows] == [6, 4, 1, 6, 10, 5]
        assert [r[6] for r in rows] == [0, 0, 0, 0, 0, 1]
        enums = dict(con.execute("SELECT value, description FROM enums WHERE name = 'status'").fetchall())
        assert enums[6] == "Exact solution" and enums[4] == "Timeout" and enums[10] == "Dense check failed"
        # progress: OMPL's periodic samples (every 10 ms up to the run's end) of the best cost so far
        prog = con.execute("SELECT runid, time, best_cost FROM progress ORDER BY runid, time").fetchall()
        first = con.execute("SELECT MIN(id) FROM runs").fetchone()[0]
        mine = [p[1:] for p in prog if p[0] == first]
        assert [t for t, _ in mine] == pytest.approx([0.01 * k for k in range(1, 126)])  # time_s = 1.25
        assert {c for t, c in mine if t < 0.5 - 1e-9} == {None}  # no solution yet: NULL
        assert {c for t, c in mine if 0.5 - 1e-9 < t < 1.0 - 1e-9} == {0.85}  # the better of the two at 0.5
        assert {c for t, c in mine if t > 1.0 - 1e-9} == {0.8}
        assert len({p[0] for p in prog}) == 6  # every run is sampled, as OMPL does
        assert {p[2] for p in prog if p[0] == first + 1} == {None}  # the timeout never had a solution


def test_a_sweep_gives_one_planner_per_setting(tmp_path: Path) -> None:
    """Trials of one planner under two settings are two OMPL planners, each with its own parameters."""
    recs = [
        record("bbirrt", q, 0, True, "exact", planner_params={"refine_iterations": ri, "step": 0.05})
        for ri in (40, 0)
        for q in range(2)
    ]
    recs.append(record("rrt_star_connect", 0, 0, True, "exact"))
    log = write_log(tmp_path / "sweep.log", recs, experiment="sweep", version="towerbench version 0.1.0")
    with parse(log, tmp_path / "s.db") as con:
        cfgs = dict(con.execute("SELECT name, settings FROM plannerConfigs").fetchall())
        assert set(cfgs) == {"bbirrt [refine_iterations=40]", "bbirrt [refine_iterations=0]", "rrt_star_connect"}
        assert "refine_iterations = 0" in cfgs["bbirrt [refine_iterations=0]"]
        assert "refine_iterations = 40" in cfgs["bbirrt [refine_iterations=40]"]
        runs = con.execute(
            "SELECT p.name, COUNT(*) FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id GROUP BY p.name"
        ).fetchall()
        assert dict(runs) == {
            "bbirrt [refine_iterations=0]": 2,
            "bbirrt [refine_iterations=40]": 2,
            "rrt_star_connect": 1,
        }


def test_format_details(records: list[dict]) -> None:
    text = format_log(records[:1], experiment="e", seed=3, time_limit=1.0)
    lines = text.splitlines()
    assert lines[0] == "Experiment e" and "3 is the random seed" in lines and lines[-1] == "."
    assert f"{len(RUN_PROPERTIES)} properties for each run" in lines
    run_line = next(ln for ln in lines if ln.startswith("1.25; "))
    assert run_line.endswith("; ") and run_line.count("; ") == len(RUN_PROPERTIES)
    assert "status|" + "|".join(STATUS_ENUM) in lines
    assert status_index("exact") == 6 and status_index("nonsense") == 0
