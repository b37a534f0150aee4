"""Every planning space runs each applicable planner end to end via ``towerbench run`` (one Hydra multirun each).

One screened test query per space (region 2), every registered planner whose ``spaces`` include it, the
first exact solution within 30 s: every job must write one record with an exact, densely re-checked path
(``geometric_success``) and its executability verdict. Slow (``-m slow``): about two dozen planner processes
per space. The ``task_free`` space has its own runner test (``tests/experiment/test_task_free.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from towerbench.planner import available_planners, get_planner_class

pytestmark = pytest.mark.slow

REGION = 2


@pytest.mark.parametrize("space", ["task", "joint"])
def test_every_applicable_planner_runs_through_towerbench_run(tmp_path: Path, space: str) -> None:
    names = [n for n in available_planners() if space in get_planner_class(n).spaces]
    assert len(names) >= 10
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "towerbench.cli",
        "run",
        "-m",
        f"planner={','.join(names)}",
        f"region={REGION}",
        f"space={space}",
        "split=test",
        "queries=[0]",
        "stop_at_first=true",
        "time_limit=30",
        "record=false",
        "progress=false",
        f"hydra.sweep.dir={sweep}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    records = {}
    for path in sorted(sweep.glob("*/results.jsonl")):
        (line,) = path.read_text().splitlines()
        rec = json.loads(line)
        records[rec["planner"]] = rec
    assert sorted(records) == sorted(names)
    failed = {n: r["status"] for n, r in records.items() if not r["geometric_success"]}
    assert not failed, failed
    for rec in records.values():
        assert rec["space"] == space and rec["split"] == "test" and rec["query_difficulty"] is not None
        assert rec["execution_failure"] is None or not rec["executable"]
        assert rec["joint_trajectory"] and len(rec["joint_trajectory"][0]) == 6
