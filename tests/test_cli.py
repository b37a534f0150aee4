"""The installed console script: export and show from an unrelated directory, typed errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from towerbench.cli import main

SCRIPT = shutil.which("towerbench") or str(Path(sys.executable).with_name("towerbench"))


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([SCRIPT, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_export_and_show_from_unrelated_cwd(tmp_path: Path) -> None:
    out = tmp_path / "scene"
    r = _run(["export", "region=2", f"out={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "scene.json").read_text())
    assert doc["region"]["id"] == 2 and (out / "tower.urdf").exists() and (out / "robot.urdf").exists()
    png = tmp_path / "r2.png"
    r = _run(["show", "region=2", "query=1", f"out={png}", "width=160", "height=120"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r2.png", "scene"]  # nothing else written


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["export", "region=9", "out=x"], "region"),
        (["export", "region=2"], "out"),
        (["show", "region=2", "query=500"], "out of range"),
        (["show", "colour=red"], "unknown key"),
        (["show", "region"], "key=value"),
        (["exprot", "region=2"], "did you mean 'export'"),
    ],
)
def test_bad_input_one_line_no_traceback(args: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 or args[0] == "exprot"


def test_planners_lists_registered(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["planners"]) == 0
    names = capsys.readouterr().out.split()
    assert {"bbirrt", "rrt_star_connect", "a_star", "ompl_rrt_connect"} <= set(names)
