"""``towerbench run``: the installed console script, the Hydra config, multirun, resume and bad input.

The tower problems are swapped for :class:`towerbench.testing.ToyProblem` through the
``problem_factory`` key, and the planners come from a throw-away plugin distribution written into a
temporary directory (an entry point in the ``towerbench.planners`` group, as a third party would ship).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from toy_plugin import FACTORY

from towerbench.experiment.schema import TRIAL_SCHEMA


def towerbench(args: list[str], cwd: Path, plugin: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run the installed console script (the venv's bin) from ``cwd``."""
    exe = shutil.which("towerbench", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    assert exe is not None, "the towerbench console script is not installed"
    env = {**os.environ, "PYTHONPATH": str(plugin)}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([exe, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def keys(records: list[dict]) -> list[tuple]:
    return [(r["planner"], r["region"], r["query"], r["run"], r["space"], r["seed"]) for r in records]


def assert_one_line_error(proc: subprocess.CompletedProcess[str], needle: str) -> None:
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and "leaked" not in ln]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("towerbench: error:") and needle in lines[0], lines[0]


# --------------------------------------------------------------------------- the console script
def test_console_script_end_to_end(tmp_path: Path, plugin_dir: Path) -> None:
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    out = tmp_path / "out"
    args = [
        "planner=toy_line",
        "region=1",
        "queries=[0,1,2]",
        "runs=2",
        "time_limit=2",
        FACTORY,
        f"hydra.run.dir={out}",
    ]
    proc = towerbench(["run", *args], cwd, plugin_dir)
    assert proc.returncode == 0, proc.stderr
    assert list(cwd.iterdir()) == []  # nothing in the working directory
    records = read_jsonl(out / "results.jsonl")
    for r in records:
        jsonschema.validate(r, TRIAL_SCHEMA)
    assert keys(records) == [("toy_line", 1, q, r, "task", 0) for q in (0, 1, 2) for r in (0, 1)]
    by_q = {(r["query"], r["run"]): r for r in records}
    assert by_q[0, 0]["executable"] and by_q[0, 0]["cost_cm"] == pytest.approx(100 * 0.8 * 3**0.5)
    assert by_q[1, 0]["executable"] and by_q[1, 1]["executable"] and by_q[1, 0]["iterations"] >= 1
    assert by_q[1, 0]["trial_seed"] != by_q[1, 1]["trial_seed"]
    assert by_q[1, 0]["ee_path"] != by_q[1, 1]["ee_path"]  # each run its own random stream
    assert by_q[1, 0]["collision_checks"] > 0
    assert [by_q[2, r]["status"] for r in (0, 1)] == ["invalid_start"] * 2
    assert by_q[2, 0]["executable"] is False and "toy box" in by_q[2, 0]["error"]
    assert records[0]["versions"]["planner_distribution"] == "tb-toy-plugin 0.1"
    assert records[0]["host"]["cores"] >= 1
    assert (out / ".hydra" / "config.yaml").exists()
    if importlib.util.find_spec("towerbench.experiment.recording") is not None:
        assert (out / "trials.mcap").stat().st_size > 0 and "recording stopped" not in proc.stdout + proc.stderr
    # summary table: 4 valid trials, all solved; the invalid query counted apart
    assert "SR (%)" in proc.stdout and "Cost (cm)" in proc.stdout
    assert "6/6" in proc.stderr  # the progress bar: trials done / total
    row = next(ln for ln in proc.stdout.splitlines() if ln.startswith("toy_line"))
    assert row.split()[2:4] == ["4", "2"] and row.split()[-1] == "100.0"
    assert (out / "summary.txt").read_text() in proc.stdout
    # the OMPL log parses into a database with every run
    db = tmp_path / "b.db"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "ompl.ompl_benchmark_statistics",
            *map(str, sorted((out / "ompl_benchmark").glob("*.log"))),
            "-d",
            str(db),
        ],
        check=True,
        capture_output=True,
    )
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 6
        assert con.execute("SELECT SUM(solved) FROM runs").fetchone()[0] == 4


def test_killed_sweep_resumes_without_redoing_trials(tmp_path: Path, plugin_dir: Path) -> None:
    out = tmp_path / "out"
    args = ["run", "planner=toy_line", "region=2", "queries=[0,1]", "runs=2", FACTORY, f"hydra.run.dir={out}"]
    assert towerbench(args, tmp_path, plugin_dir).returncode == 0
    results = out / "results.jsonl"
    lines = results.read_text().splitlines(keepends=True)
    assert len(lines) == 4
    # a kill mid-write: one finished trial and half of the next line survive
    results.write_text(lines[0] + lines[1][: len(lines[1]) // 2])
    proc = towerbench(args, tmp_path, plugin_dir)
    assert proc.returncode == 0, proc.stderr
    after = results.read_text().splitlines(keepends=True)
    assert len(after) == 4 and after[0] == lines[0]  # the finished trial was kept, not redone
    assert sorted(keys(read_jsonl(results))) == sorted(set(keys(read_jsonl(results))))
    assert (out / "results.rejected.jsonl").read_text() == lines[1][: len(lines[1]) // 2] + "\n"
    # the rerun has new trials with the same seeds: identical random streams give identical paths
    assert [json.loads(x)["ee_path"] for x in after[1:]] == [json.loads(x)["ee_path"] for x in lines[1:]]
    # a third run has nothing left to do
    towerbench(args, tmp_path, plugin_dir)
    assert results.read_text().splitlines(keepends=True) == after


def test_joblib_multirun_separate_output_dirs(tmp_path: Path, plugin_dir: Path) -> None:
    sweep = tmp_path / "sweep"
    proc = towerbench(
        [
            "run",
            "-m",
            "planner=toy_line",
            "region=1,2",
            "queries=[0]",
            "runs=1",
            FACTORY,
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            f"hydra.sweep.dir={sweep}",
            "progress=false",
        ],
        tmp_path,
        plugin_dir,
    )
    assert proc.returncode == 0, proc.stderr
    files = sorted(sweep.glob("*/results.jsonl"))
    assert [f.parent.name for f in files] == ["0_toy_line_region1", "1_toy_line_region2"]
    assert [read_jsonl(f)[0]["region"] for f in files] == [1, 2]
    assert all(any((f.parent / "ompl_benchmark").glob("*.log")) for f in files)


@pytest.mark.parametrize(
    ("override", "needle"),
    [("runs=abc", "runs=abc"), ("queries=[999]", "out of range")],
)
def test_console_script_bad_input(tmp_path: Path, plugin_dir: Path, override: str, needle: str) -> None:
    out = tmp_path / "out"
    proc = towerbench(
        ["run", "planner=toy_line", "region=1", FACTORY, override, f"hydra.run.dir={out}"],
        tmp_path,
        plugin_dir,
    )
    assert_one_line_error(proc, needle)
    assert not (out / "results.jsonl").exists()


# --------------------------------------------------------------------------- in process
@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("planner=nope", "unknown planner 'nope'"),
        ("region=7", "unknown region 7"),
        ("region=x", "region=x"),
        ("time_limit=-1", "time_limit must be > 0"),
        ("max_iterations=0", "max_iterations"),
        ("runs=abc", "could not be converted to Integer"),
        ("queries=[999]", "out of range"),
        ("space=polar", "space must be one of"),
        ("queries=[0", "invalid config"),
        ("planner.params.bogus=1", "not in struct"),
        ("+planner.params.bogus=1", "unknown parameter"),
        ("runs=2.5", "runs=2.5"),
        ("execute=maybe", "execute=maybe"),
        ("planner.params.samples=abc", "samples='abc'"),  # the planner class validates, before any trial
        ("-m time_limit=-2,1", "time_limit must be > 0"),  # a sweep stops at the bad job
    ],
)
def test_bad_input_is_one_line(
    override: str, needle: str, in_process_plugin: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    from towerbench.cli import main

    out = tmp_path / "out"
    flags = [a for a in override.split() if a.startswith("-")]  # Hydra flags go first
    rest = [a for a in override.split() if not a.startswith("-")]
    args = ["run", *flags, "planner=toy_line", "region=1", FACTORY, *rest]
    args += [f"hydra.run.dir={out}", f"hydra.sweep.dir={out}"]
    assert main(args) == 2
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("towerbench: error:") and needle in lines[0], err
    assert not list(out.rglob("results.jsonl"))  # the error came before any trial


def test_compose_api(in_process_plugin: Path) -> None:
    from hydra import compose, initialize_config_module

    from towerbench.experiment.config import register_configs, validate

    register_configs()
    with initialize_config_module("towerbench.conf", version_base="1.3"):
        default = compose("run")
        assert default.planner.name == "bbirrt" and default.region == 2
        assert (default.space, default.time_limit, default.runs, default.queries) == ("task", 5.0, 1, None)
        cfg = compose(
            "run",
            overrides=[
                "planner=toy_line",
                "region=3",
                "space=joint",
                "runs=3",
                "queries=[0,2]",
                "stop_at_first=true",
                "max_iterations=50",
            ],
        )
        spec = validate(cfg)
        with pytest.raises(Exception, match="abc"):
            compose("run", overrides=["runs=abc"])
    assert (spec.planner, spec.region, spec.space, spec.runs, spec.queries) == (
        "toy_line",
        3,
        "joint",
        3,
        (0, 2),
    )
    assert (spec.stop_at_first, spec.max_iterations) == (True, 50)
    assert spec.planner_params == {"samples": 4000}  # resolved: the class's defaults


def test_runner_in_process_seeds_crash_and_problem_factory(in_process_plugin: Path, tmp_path: Path) -> None:
    import dataclasses

    from towerbench.experiment.config import validate
    from towerbench.experiment.runner import TrialRunner, trial_seed

    base = {
        "planner": {"name": "toy_line", "params": {}},
        "region": {"id": 1},
        "space": "task",
        "time_limit": 1.0,
        "runs": 2,
        "seed": 7,
        "queries": [1],
        "margin": 0.005,
        "progress": False,
        "problem_factory": "toy",
    }
    spec = validate(base)
    made = []

    def factory(s):  # the injectable problem factory: any callable RunSpec -> ProblemSource
        import tb_toy_plugin

        made.append(s)
        return tb_toy_plugin.ToySource(s)

    a = TrialRunner(spec, tmp_path / "a", problem_factory=factory).run()
    b = TrialRunner(dataclasses.replace(spec, seed=7), tmp_path / "b", problem_factory=factory).run()
    assert len(made) == 2 and [r["trial_seed"] for r in a] == [trial_seed(7, 1, 1, k)[0] for k in (0, 1)]
    assert [r["ee_path"] for r in a] == [r["ee_path"] for r in b]  # same seeds, same streams
    crash = TrialRunner(
        dataclasses.replace(spec, planner="toy_crash", planner_params={}), tmp_path / "c", problem_factory=factory
    )
    recs = crash.run()
    assert [r["status"] for r in recs] == ["crash", "crash"] and "boom" in recs[0]["error"]
    assert [r["trial_seed"] for r in recs] == [r["trial_seed"] for r in a]  # every planner sees the same seeds
    assert trial_seed(7, 1, 1, 0)[0] != trial_seed(7, 2, 1, 0)[0] != trial_seed(8, 1, 1, 0)[0]


def _tower_ready() -> str | None:
    """Why the real tower problems cannot run yet (None when they can)."""
    try:
        from towerbench.queries.model import load_queries
        from towerbench.world import World

        load_queries(2)
        World(2).close()
    except Exception as err:  # robot, tower or query assets still missing
        return f"tower problems not available: {type(err).__name__}: {err}"
    return None


def test_real_tower_bbirrt_region2(tmp_path: Path, plugin_dir: Path) -> None:
    """The project's main job (as CI runs it), on the real tower world with the real planner."""
    reason = _tower_ready()
    if reason:
        pytest.skip(reason)
    out = tmp_path / "out"
    proc = towerbench(
        [
            "run",
            "planner=bbirrt",
            "region=2",
            "runs=1",
            "queries=[0]",
            "time_limit=3",
            "stop_at_first=true",
            f"hydra.run.dir={out}",
        ],
        tmp_path,
        plugin_dir,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    (rec,) = read_jsonl(out / "results.jsonl")
    jsonschema.validate(rec, TRIAL_SCHEMA)
    assert (rec["planner"], rec["region"], rec["query"], rec["space"]) == ("bbirrt", 2, 0, "task")
    assert rec["collision_checks"] > 0 or rec["status"] in ("invalid_start", "invalid_goal")
    if rec["executable"]:
        assert rec["cost_cm"] > 0 and len(rec["joint_path"][0]) == 6


def test_named_queries_with_execution_reach_the_leaderboard(tmp_path: Path, plugin_dir: Path) -> None:
    """``query_file=named execute=true``: Tests A/B planned and executed, then the measured Table 6 rows."""
    reason = _tower_ready()
    if reason:
        pytest.skip(reason)
    out = tmp_path / "results" / "bbirrt"
    proc = towerbench(
        [
            "run",
            "planner=bbirrt",
            "region=1",
            "query_file=named",
            "execute=true",
            "runs=1",
            "time_limit=3",
            "record=false",
            "progress=false",
            f"hydra.run.dir={out}",
        ],
        tmp_path,
        plugin_dir,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    recs = read_jsonl(out / "results.jsonl")
    assert [r["query_name"] for r in recs] == ["test_a", "test_b"]
    for rec in recs:
        jsonschema.validate(rec, TRIAL_SCHEMA)
        assert rec["execute"] is True and rec["query_file"] == "named"
        if rec["geometric_success"]:  # every geometric success is executed, executable or not, in both modes
            for suffix, duration in (("", "execution_duration_s"), ("_waypoints", "execution_duration_waypoints_s")):
                assert isinstance(rec[f"executed{suffix}"], bool) and rec[f"execution_reason{suffix}"] is not None
                assert rec[duration] > 0
        else:
            assert rec["executed"] is None and rec["executed_waypoints"] is None
    board = tmp_path / "board"
    proc = towerbench(
        ["leaderboard", f"results={tmp_path / 'results'}", f"out={board}", "plots=false"], tmp_path, plugin_dir
    )
    assert proc.returncode == 0, proc.stderr
    index = (board / "index.md").read_text()
    assert "## Tests A and B (Region 1, named queries), measured" in index
    row = next(line for line in index.splitlines() if line.startswith("| test_a | BBI-RRT* Connect |"))
    expected = 100 * sum(bool(r["executed"]) for r in recs if r["query_name"] == "test_a")
    assert f"| {expected} |" in row and "| 0.66 | 71.89 |" in row  # measured next to the paper's Table 6
    # the named runs stay out of the region tables (their query 0 is not region 1's query 0)
    assert not (board / "region1.md").exists()


def test_named_queries_need_region_1(tmp_path: Path, plugin_dir: Path) -> None:
    proc = towerbench(
        ["run", "planner=bbirrt", "region=2", "query_file=named", f"hydra.run.dir={tmp_path}"], tmp_path, plugin_dir
    )
    assert_one_line_error(proc, "region 1")
