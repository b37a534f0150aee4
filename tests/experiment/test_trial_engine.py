"""The trial engine and the run directory: identity, resume, quarantine, locking, recordings, faults.

Jobs run in-process over a toy problem source (:class:`towerbench.testing.ToyProblem`, no PyBullet) with a real
registered planner, so every test exercises the same :class:`~towerbench.experiment.runner.TrialRunner` code path
that ``towerbench run`` does.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from towerbench.errors import OutputError, QueryError
from towerbench.experiment import results as res
from towerbench.experiment.config import RunSpec
from towerbench.experiment.runner import LOCK_NAME, RECORDING_NAME, SUMMARY_NAME, TrialRunner, run_dir_lock
from towerbench.experiment.trial import run_trial, trial_seed
from towerbench.planner import Budget, make_planner
from towerbench.testing import ToyProblem


class ToySource:
    """Query 0: free space; query 1: a wall with a gap."""

    region = 1

    def __init__(self, spec: RunSpec) -> None:
        self.closed = False

    def query_names(self) -> list[str]:
        return ["free", "wall"]

    def problem(self, query: int) -> ToyProblem:
        return ToyProblem(dim=3) if query == 0 else ToyProblem.wall(3, gap=0.25)

    def metrics(self, problem: ToyProblem, path: np.ndarray) -> dict[str, Any]:
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        return {
            "cost_cm": 100 * length,
            "joint_length_rad": length,
            "smoothness": 0.0,
            "min_manipulability": 0.5,
            "mean_manipulability": 0.5,
            "min_clearance_m": 0.01,
            "joint_path": path.tolist(),
            "ee_path": path.tolist(),
        }

    def close(self) -> None:
        self.closed = True


SPEC = RunSpec(
    planner="rrt_star_connect",
    planner_params={},
    region=1,
    space="task",
    time_limit=1.0,
    stop_at_first=False,
    max_iterations=None,
    runs=2,
    seed=0,
    queries=None,
    margin=0.005,
    query_file=None,
    record=False,
    progress=False,
)


def run(spec: RunSpec, out: Path, **kw: Any) -> list[dict[str, Any]]:
    return TrialRunner(spec, out, problem_factory=ToySource, **kw).run()


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


# ---------------------------------------------------------------------- identity and resume
def test_identity_covers_every_field_that_changes_an_outcome() -> None:
    base = {k: None for k in res.IDENTITY_FIELDS} | {"planner": "p", "planner_params": {"a": 1}, "versions": {}}
    ids = {res.trial_identity(base)}
    for k in res.IDENTITY_FIELDS:
        ids.add(res.trial_identity({**base, k: "changed"}))
    ids.add(res.trial_identity({**base, "versions": {"towerbench": "9.9"}}))
    assert len(ids) == len(res.IDENTITY_FIELDS) + 2
    # host, timing and outcome fields are not identity
    assert res.trial_identity({**base, "host": {"x": 1}, "time_s": 3.0}) == res.trial_identity(base)
    # key order of params does not matter
    assert res.trial_identity({**base, "planner_params": {"b": 2, "a": 1}}) == res.trial_identity(
        {**base, "planner_params": {"a": 1, "b": 2}}
    )


@pytest.mark.parametrize(
    "change",
    [
        {"time_limit": 0.5},
        {"margin": 0.004},
        {"max_iterations": 50},
        {"collision": "exact"},
        {"query_file": "other.json"},
        {"stop_at_first": True},
        {"planner_params": {"refine_iterations": 3}},
        {"seed": 5},
    ],
    ids=lambda c: next(iter(c)),
)
def test_resume_after_a_config_change_reruns(tmp_path: Path, change: dict[str, Any]) -> None:
    first = run(SPEC, tmp_path)
    assert len(first) == 4 and all(r["executable"] for r in first)
    again = run(SPEC, tmp_path)  # same config: nothing runs, same records
    assert [r["trial_id"] for r in again] == [r["trial_id"] for r in first]
    assert len(lines(tmp_path / res.RESULTS_NAME)) == 4
    changed = run(dataclasses.replace(SPEC, **change), tmp_path)
    assert len(lines(tmp_path / res.RESULTS_NAME)) == 8, "a changed setting must run its trials anew"
    assert not {r["trial_id"] for r in changed} & {r["trial_id"] for r in first}
    assert len(changed) == 4  # the job's records are its own setting's only


def test_records_carry_identity_seed_and_provenance(tmp_path: Path) -> None:
    recs = run(SPEC, tmp_path)
    for r in recs:
        assert r["trial_id"] == res.trial_identity(r)
        assert r["trial_seed"] == trial_seed(0, 1, r["query"], r["run"])[0]
        assert "code_commit" in r and "code_dirty" in r
        assert r["planner_params"] == make_planner("rrt_star_connect").params  # resolved, not as given


def test_same_trial_read_twice_counts_once_and_settings_stay_apart(tmp_path: Path) -> None:
    run(SPEC, tmp_path / "a")
    run(SPEC, tmp_path / "b")
    run(dataclasses.replace(SPEC, planner_params={"refine_iterations": 3}), tmp_path / "c")
    merged = res.read_results(tmp_path)
    assert len(merged) == 8
    assert len({json.dumps(r["planner_params"], sort_keys=True) for r in merged}) == 2


# ---------------------------------------------------------------------- a damaged results file
@pytest.mark.parametrize(
    "bad",
    ["null", '{"planner": "x", "time_s": NaN}', '{"planner": "rrt_star_connect"}', "[1, 2]", '{"partial": '],
    ids=["null", "nan", "schema-invalid", "array", "partial"],
)
def test_invalid_lines_are_quarantined_and_rerun(tmp_path: Path, bad: str) -> None:
    run(SPEC, tmp_path)
    path = tmp_path / res.RESULTS_NAME
    good = path.read_text().splitlines()
    # damage the first trial's record (it becomes invalid) and add a bad line
    first = json.loads(good[0])
    first["time_s"] = -1.0  # schema: minimum 0
    path.write_text("\n".join([json.dumps(first), *good[1:], bad]) + "\n")
    recs = run(SPEC, tmp_path)
    assert len(recs) == 4 and all(r["time_s"] >= 0 for r in recs)
    rejected = (tmp_path / res.REJECTED_NAME).read_text().splitlines()
    assert bad in rejected and json.dumps(first) in rejected
    assert all(res.parse_line(x) for x in path.read_text().splitlines())  # only valid records remain


# ---------------------------------------------------------------------- one writer, nothing lost
def test_a_second_run_into_a_locked_directory_fails_at_once(tmp_path: Path) -> None:
    tmp_path.mkdir(exist_ok=True)
    with run_dir_lock(tmp_path):
        t0 = time.perf_counter()
        with pytest.raises(OutputError, match="another towerbench run"):
            run(SPEC, tmp_path)
        assert time.perf_counter() - t0 < SPEC.time_limit  # refused before any trial
    assert not (tmp_path / res.RESULTS_NAME).exists()
    assert len(run(SPEC, tmp_path)) == 4  # the lock is released with its holder


def test_two_concurrent_runs_never_run_a_trial_twice(tmp_path: Path) -> None:
    errors: list[BaseException] = []

    def job() -> None:
        try:
            run(SPEC, tmp_path)
        except OutputError as err:
            errors.append(err)

    threads = [threading.Thread(target=job) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    ids = [r["trial_id"] for r in lines(tmp_path / res.RESULTS_NAME)]
    assert len(ids) == len(set(ids)) == 4
    assert len(errors) <= 1


def test_resume_keeps_earlier_recordings(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    rec_spec = dataclasses.replace(SPEC, record=True, queries=(0,))
    run(rec_spec, tmp_path)
    first = (tmp_path / RECORDING_NAME).read_bytes()
    assert first
    recs = run(dataclasses.replace(rec_spec, queries=(0, 1)), tmp_path)
    assert (tmp_path / RECORDING_NAME).read_bytes() == first, "a resumed run must not truncate the recording"
    assert {r["recording"] for r in recs} == {RECORDING_NAME, "trials.1.mcap"}
    for name in (RECORDING_NAME, "trials.1.mcap"):
        with open(tmp_path / name, "rb") as fh:
            assert make_reader(fh).get_summary() is not None  # finished files
    assert (tmp_path / LOCK_NAME).exists()


def test_output_under_a_file_is_a_one_line_error(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        run(SPEC, tmp_path / "f" / "out")


def test_full_disk_keeps_finished_trials_summary_and_log(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runner = TrialRunner(SPEC, tmp_path, problem_factory=ToySource)
    runner.write_summary(runner.run())
    summary = (tmp_path / SUMMARY_NAME).read_text()
    log = [f.read_text() for f in sorted((tmp_path / "ompl_benchmark").glob("*.log"))]
    calls = {"n": 0}
    real_append = res.ResultsWriter.append

    def append(self: res.ResultsWriter, record: dict[str, Any]) -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] > 1:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        return real_append(self, record)

    monkeypatch.setattr(res.ResultsWriter, "append", append)
    with pytest.raises(OutputError, match="disk full"):
        run(dataclasses.replace(SPEC, time_limit=0.5), tmp_path)
    assert len(lines(tmp_path / res.RESULTS_NAME)) == 5  # 4 old + the one that fit
    assert (tmp_path / SUMMARY_NAME).read_text() == summary
    assert [f.read_text() for f in sorted((tmp_path / "ompl_benchmark").glob("*.log"))] == log


# ---------------------------------------------------------------------- the engine itself
def test_run_trial_counts_checks_and_catches_a_crash() -> None:
    planner = make_planner("rrt_star_connect")
    problem = ToyProblem.wall(3, gap=0.25)
    out = run_trial(planner, problem, Budget(time_limit=1.0), trial_seed(0, 1, 1, 0)[1])
    assert out.success and out.collision_checks == problem.n_collision_checks > 0

    class Boom:
        name = "boom"

        def solve(self, *a: Any, **k: Any) -> None:
            raise RuntimeError("boom")

    crashed = run_trial(Boom(), ToyProblem(3), Budget(time_limit=1.0), np.random.default_rng(0))  # type: ignore[arg-type]
    assert crashed.status == "crash" and crashed.error == "RuntimeError: boom" and not crashed.success


def test_the_engine_records_the_checks_planner_solve_counted_and_counts_a_crash_itself() -> None:
    from towerbench.planner import Planner

    problem = ToyProblem.wall(3, gap=0.25)
    out = run_trial(
        make_planner("bbirrt"), problem, Budget(time_limit=5.0, max_iterations=50), trial_seed(0, 1, 1, 0)[1]
    )
    assert out.result is not None and out.collision_checks == out.result.collision_checks == problem.n_collision_checks
    assert out.motion_checks == out.result.motion_checks == problem.n_motion_checks > 0

    class Midway(Planner):
        """Checks two motions, then crashes: no result, so the engine differences the problem's counters."""

        name = "midway"

        def _solve(self, problem: Any, deadline: Any, rng: Any, progress: Any) -> Any:
            problem.is_motion_valid(problem.start, problem.goal)
            problem.is_motion_valid(problem.goal, problem.start)
            raise RuntimeError("midway")

    shared = ToyProblem.wall(3, gap=0.25)
    shared.is_valid(shared.start)  # the counters of a shared problem are differenced, not read
    n0 = shared.n_collision_checks
    crashed = run_trial(Midway(), shared, Budget(time_limit=1.0), np.random.default_rng(0))
    assert crashed.status == "crash" and crashed.result is None
    assert crashed.motion_checks == 2 and crashed.collision_checks == shared.n_collision_checks - n0 > 2


def test_trial_seed_is_independent_of_what_ran_before() -> None:
    a = trial_seed(3, 2, 1, 0)[1].random(4)
    trial_seed(3, 2, 0, 0)[1].random(100)
    assert np.array_equal(a, trial_seed(3, 2, 1, 0)[1].random(4))
    assert trial_seed(3, 2, 1, 0)[0] != trial_seed(3, 2, 1, 1)[0]


# ---------------------------------------------------------------------- query input
@pytest.mark.parametrize(
    "doc, match",
    [
        ({"queries": 5}, "not a query set"),
        ({"queries": []}, "empty"),
        ({"format": "other/9", "queries": [{}]}, "unknown format"),
        ({"region": 3, "queries": [{}]}, "for region 3, not region 1"),
        ({"queries": [5]}, "must be a JSON object"),
    ],
)
def test_bad_query_files_are_refused(tmp_path: Path, doc: dict[str, Any], match: str) -> None:
    from towerbench.queries.model import load_query_file

    f = tmp_path / "q.json"
    f.write_text(json.dumps(doc))
    with pytest.raises(QueryError, match=match):
        load_query_file(f, region=1)


def _region1_query(**edit: Any) -> dict[str, Any]:
    from towerbench.queries.model import load_queries

    d = load_queries(1)[0].to_dict()
    for end, joints in edit.items():
        d[end]["joints"] = joints
    return d


@pytest.mark.parametrize(
    "edit, match",
    [
        ({"start": [0.1, float("nan"), 0, 0, 0, 0]}, "6 finite numbers"),
        ({"goal": [0.1, 0.2]}, "6 finite numbers"),
        ({"start": "abc"}, "6 numbers"),
    ],
)
def test_bad_query_joints_are_refused(edit: dict[str, Any], match: str) -> None:
    from towerbench.queries.model import Query

    with pytest.raises(QueryError, match=match):
        Query.from_dict(json.loads(json.dumps(_region1_query(**edit))))


def test_joints_that_do_not_match_the_position_are_refused() -> None:
    from towerbench.problem import make_problem
    from towerbench.queries.model import Query

    d = _region1_query()
    q = Query.from_dict(d)
    make_problem(1, q, "joint")  # the frozen query itself is consistent
    d["goal"]["joints"] = d["start"]["joints"]
    with pytest.raises(QueryError, match="mm from the query's goal position"):
        make_problem(1, Query.from_dict(d), "joint")


@pytest.mark.parametrize("query", ["abc", 1.7, True, None])
def test_make_problem_refuses_a_non_integer_query(query: Any) -> None:
    from towerbench.problem import make_problem

    with pytest.raises(QueryError, match="query must be a query index"):
        make_problem(2, query)


# ---------------------------------------------------------------------- signals and cold caches (processes)
_SIGTERM_JOB = textwrap.dedent(
    """
    import sys
    from towerbench.experiment.config import RunSpec
    from towerbench.experiment.runner import TrialRunner, Terminated
    spec = RunSpec(planner="ompl_rrt_star", planner_params={}, region=1, space="task", time_limit=30.0,
                   stop_at_first=False, max_iterations=None, runs=1, seed=0, queries=(0, 1), margin=0.005,
                   query_file=None, record=True, progress=False)
    try:
        TrialRunner(spec, sys.argv[1]).run()
    except Terminated:
        sys.exit(143)
    sys.exit(0)
    """
)


def test_sigterm_finishes_the_recording_and_removes_the_world_tempdir(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    out = tmp_path / "out"
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    proc = subprocess.Popen([sys.executable, "-c", _SIGTERM_JOB, str(out)], env=env)
    deadline = time.monotonic() + 240
    while not (out / "results.jsonl").exists() or not (out / RECORDING_NAME).exists():
        assert proc.poll() is None, "the job ended before it was signalled"
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert any(tmpdir.iterdir()), "the world's temp dir exists while the job runs"
    time.sleep(2.0)  # inside the first 30 s trial
    proc.terminate()
    assert proc.wait(timeout=60) == 143
    assert not any(tmpdir.iterdir()), "SIGTERM left a temp dir behind"
    with open(out / RECORDING_NAME, "rb") as fh:
        assert make_reader(fh).get_summary() is not None, "SIGTERM left the MCAP unfinished"


@pytest.mark.slow  # compiles every kernel from a cold cache (2 min on this 2-core machine)
def test_cold_numba_cache_solves_on_the_first_trial(tmp_path: Path) -> None:
    """A fresh process with an empty NUMBA_CACHE_DIR: compilation happens before the clock starts."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    code = textwrap.dedent(
        """
        import json, sys
        from towerbench.experiment.config import RunSpec
        from towerbench.experiment.runner import TrialRunner
        spec = RunSpec(planner="bbirrt", planner_params={}, region=2, space="task", time_limit=2.0,
                       stop_at_first=False, max_iterations=None, runs=1, seed=0, queries=(0,), margin=0.005,
                       query_file=None, record=False, progress=False)
        (r,) = TrialRunner(spec, sys.argv[1]).run()
        print(json.dumps({"executable": r["executable"], "status": r["status"], "time_s": r["time_s"]}))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["executable"], out
    assert out["time_s"] <= 2.0 + 0.5


def test_atomic_write_keeps_the_old_file_when_the_write_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "summary.txt"
    target.write_text("old table\n")
    real = Path.write_text

    def failing(self: Path, text: str, *a: Any, **k: Any) -> int:
        real(self, text[:3], *a, **k)  # a partial write, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", failing)
    with pytest.raises(OSError):
        res.write_atomic(target, "new table\n")
    monkeypatch.undo()
    assert target.read_text() == "old table\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.txt"]


# ---------------------------------------------------------------------- the console script refuses bad input
def _towerbench(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).parent / "towerbench"
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run([str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "case",
    ["output_under_a_file", "queries_not_a_list", "queries_empty", "file_for_region_3", "problem_factory_import"],
)
def test_cli_refuses_bad_input_with_one_line(tmp_path: Path, case: str) -> None:
    (tmp_path / "afile").write_text("x")
    q = tmp_path / "q.json"
    args = [
        "planner=a_star",
        "region=1",
        "runs=1",
        "time_limit=0.5",
        "record=false",
        "progress=false",
        f"hydra.run.dir={tmp_path / 'out'}",
    ]
    expect = {
        "output_under_a_file": "afile",
        "queries_not_a_list": "not a query set",
        "queries_empty": "empty",
        "file_for_region_3": "for region 3, not region 1",
        "problem_factory_import": "unknown problem_factory",
    }[case]
    if case == "output_under_a_file":
        args[-1] = f"hydra.run.dir={tmp_path / 'afile' / 'out'}"
    elif case == "problem_factory_import":
        args.append("problem_factory=os:system")
    else:
        from towerbench.queries.model import load_queries

        doc = {
            "queries_not_a_list": {"queries": 5},
            "queries_empty": {"queries": []},
            "file_for_region_3": {
                "format": "towerbench-queries/1",
                "region": 3,
                "queries": [load_queries(1)[0].to_dict()],
            },
        }[case]
        q.write_text(json.dumps(doc))
        args.append(f"query_file={q}")
    proc = _towerbench(["run", *args], tmp_path)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    err = [ln for ln in proc.stderr.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert "Traceback" not in proc.stderr
    assert len(err) == 1 and err[0].startswith("towerbench: error:") and expect in err[0], proc.stderr
