"""The leaderboard regenerated from a real (small) sweep of the installed console script.

`.ci/run` runs a small sweep and points ``TOWERBENCH_CI_SWEEP`` at it; without it this test makes its own
tiny sweep (two planners, one region, two trials each).
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from towerbench.report import leaderboard as lb

SCRIPT = shutil.which("towerbench") or str(Path(sys.executable).with_name("towerbench"))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    given = os.environ.get("TOWERBENCH_CI_SWEEP")
    if given:
        return Path(given)
    root = tmp_path_factory.mktemp("sweep")
    args = [
        SCRIPT,
        "run",
        "-m",
        "planner=bbirrt,ompl_rrt_connect",
        "region=3",
        "queries=[0,1]",
        "runs=1",
        "time_limit=0.5",
        "record=false",
        f"hydra.sweep.dir={root}",
    ]
    r = subprocess.run(args, cwd=root, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return root


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_tables_come_from_the_results(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "board"
    lb.write_leaderboard(sweep, out, make_plots=True, n_boot=200, command="test")
    records = lb.load_results(sweep).records
    assert records, "the sweep wrote no trials"
    regions = sorted({r["region"] for r in records})
    for region in regions:
        md = (out / f"region{region}.md").read_text()
        header = next(ln for ln in md.splitlines() if ln.startswith("| Algorithm"))
        for col in ("Time (s)", "SD (s)", "Cost (cm)", "SD", "SR (%)"):
            assert f"| {col} |" in header
        rows = _rows(out / f"region{region}.csv")
        planners = sorted({r["planner"] for r in records if r["region"] == region})
        assert sorted(r["planner"] for r in rows) == planners  # one row per planner
        for row in rows:
            trials = [r for r in records if r["region"] == region and r["planner"] == row["planner"]]
            ok = [r for r in trials if r["executable"]]
            assert int(row["trials"]) == len(trials)
            assert float(row["time_mean_s"]) == pytest.approx(np.mean([r["time_s"] for r in trials]), rel=1e-12)
            assert float(row["success_pct"]) == pytest.approx(100.0 * len(ok) / len(trials))
            if ok:
                assert float(row["cost_mean_cm"]) == pytest.approx(np.mean([r["cost_cm"] for r in ok]), rel=1e-12)
            assert f"{float(row['time_mean_s']):.3f}" in md
        assert (out / "plots" / f"region{region}_time.png").read_bytes()[:4] == b"\x89PNG"
    again = tmp_path / "again"
    lb.write_leaderboard(sweep, again, make_plots=True, n_boot=200, command="test")
    for p in sorted(out.glob("*.md")) + sorted(out.glob("*.csv")):
        assert (again / p.name).read_bytes() == p.read_bytes()
