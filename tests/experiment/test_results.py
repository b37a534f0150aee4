"""The results store: per-trial append, schema validation, tail repair, merging, versions and host."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from towerbench.experiment.results import (
    REJECTED_NAME,
    ResultsError,
    ResultsWriter,
    done_identities,
    host_info,
    quarantine,
    read_results,
    record_identity,
    trial_identity,
    validate_record,
    versions,
)
from towerbench.experiment.schema import TRIAL_SCHEMA


def record(query: int = 0, run: int = 0, planner: str = "p", **kw: object) -> dict:
    rec = {
        "planner": planner,
        "planner_params": {"step": 0.1},
        "region": 2,
        "query": query,
        "space": "task",
        "seed": 0,
        "run": run,
        "executable": True,
        "status": "exact",
        "time_s": 0.5,
        "first_solution_time_s": 0.2,
        "cost_cm": 42.0,
        "joint_length_rad": 1.0,
        "smoothness": 0.3,
        "min_manipulability": 0.01,
        "mean_manipulability": 0.02,
        "min_clearance_m": 0.004,
        "collision_checks": 100,
        "iterations": 10,
        "joint_path": [[0.0] * 6, [0.1] * 6],
        "ee_path": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]],
        "progress": [[0.2, 42.0]],
        "versions": {},
        "host": {},
    }
    rec.update(kw)
    return rec


def test_append_validates_and_writes_one_line_per_trial(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "results.jsonl"
    with ResultsWriter(path) as w:
        w.append(record(0))
        # numpy values and NaN become plain JSON (NaN -> null)
        clean = w.append(record(1, cost_cm=np.float64(math.nan), iterations=np.int64(3), joint_path=np.zeros((2, 6))))
        assert clean["cost_cm"] is None and clean["iterations"] == 3 and clean["joint_path"] == [[0.0] * 6] * 2
        # the first line is on disk before the writer is closed (flushed per trial)
        assert len(path.read_text().splitlines()) == 2
        with pytest.raises(ResultsError, match="time_s"):
            w.append(record(2, time_s=-1.0))
        with pytest.raises(ResultsError, match="space"):
            w.append(record(3, space="polar"))
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["cost_cm"] is None


def test_missing_field_is_rejected() -> None:
    rec = record()
    del rec["collision_checks"]
    with pytest.raises(ResultsError, match="collision_checks"):
        validate_record(rec)


def test_records_from_before_the_rename_read_with_todays_names(tmp_path: Path) -> None:
    new = record(0, geometric_success=True)
    old = {k: v for k, v in new.items() if k != "executable"} | {"success": False}  # geometric, not executable
    assert validate_record(old) == {**new, "executable": False}
    # before executability: no geometric_success, the success was the geometric (and counted) one
    older = {k: v for k, v in old.items() if k != "geometric_success"} | {"success": True}
    got = validate_record(older)
    assert got["executable"] is True and got["geometric_success"] is True and "success" not in got
    # the outcome is not part of the identity: the rename leaves every trial the same trial
    assert trial_identity(got) == trial_identity(new) == record_identity(older)
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(older) + "\n")
    with ResultsWriter(path) as w:  # opening keeps the old line (it is a valid trial)
        written = w.append(record(1))
    assert written["executable"] is True and "success" not in json.loads(path.read_text().splitlines()[1])
    assert [(r["query"], r["executable"]) for r in read_results(path)] == [(0, True), (1, True)]
    assert done_identities(path) == {trial_identity(record(q)) for q in (0, 1)}


def test_a_record_has_exactly_one_name_for_its_outcome() -> None:
    schema = jsonschema.Draft202012Validator(TRIAL_SCHEMA)
    new = record()
    old = {k: v for k, v in new.items() if k != "executable"} | {"success": True}
    assert schema.is_valid(new) and schema.is_valid(old) and not schema.is_valid({**new, "success": True})
    with pytest.raises(ResultsError, match="executable"):
        validate_record({k: v for k, v in record().items() if k != "executable"})
    with pytest.raises(ResultsError, match="executable"):
        validate_record(record(success=True))


def test_partial_last_line_is_moved_aside_not_lost(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    good = json.dumps(record(0))
    path.write_text(good + "\n" + good[:40])
    assert quarantine(path) == 1
    assert path.read_text() == good + "\n"
    assert (tmp_path / REJECTED_NAME).read_text() == good[:40] + "\n"
    with ResultsWriter(path) as w:  # appending after a repair yields valid JSONL
        w.append(record(1))
    assert [r["query"] for r in read_results(path)] == [0, 1]
    # a file whose last line lacks only its newline keeps that record
    path.write_text(good)
    assert quarantine(path) == 0 and path.read_text() == good + "\n"


def test_read_and_merge_dedupes_by_identity(tmp_path: Path) -> None:
    for name, queries in (("a", [0, 1]), ("b", [1, 2])):
        with ResultsWriter(tmp_path / name / "results.jsonl") as w:
            for q in queries:
                w.append(record(q, planner="p", cost_cm=float(10 * q + (name == "b"))))
    merged = read_results(tmp_path)
    assert sorted(r["query"] for r in merged) == [0, 1, 2]
    assert next(r for r in merged if r["query"] == 1)["cost_cm"] == 11.0  # the later file wins
    assert done_identities(tmp_path / "a" / "results.jsonl") == {trial_identity(record(q)) for q in (0, 1)}
    assert done_identities(tmp_path / "missing.jsonl") == set()
    # a record's stored trial_id is its identity; older records get one from their fields
    assert record_identity({**record(3), "trial_id": "f" * 64}) == "f" * 64
    assert record_identity(record(3)) == trial_identity(record(3)) != trial_identity(record(3, run=1))


def test_same_query_other_params_are_different_trials(tmp_path: Path) -> None:
    with ResultsWriter(tmp_path / "results.jsonl") as w:
        w.append(record(0, planner_params={"step": 0.1}))
        w.append(record(0, planner_params={"step": 0.2}))
    assert len(read_results(tmp_path)) == 2


def test_versions_and_host() -> None:
    v = versions(("towerbench", "0.1.0"))
    assert v["towerbench"] and v["numpy"] == np.__version__ and v["planner_distribution"] == "towerbench 0.1.0"
    assert set(v) >= {"ompl", "pybullet", "hydra-core"}
    h = host_info()
    assert h["cores"] >= 1 and h["hostname"] and h["cpu"] and h["python"].count(".") == 2
