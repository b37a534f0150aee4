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


# --------------------------------------------------------------------------- one argument parser
def test_parse_overrides_types_from_defaults() -> None:
    from towerbench.args import REQUIRED, HelpRequested, parse_overrides
    from towerbench.errors import ConfigError

    allowed = {"n": 3, "t": 0.5, "flag": False, "ids": [1], "name": "a", "out": None, "need": REQUIRED}
    o = parse_overrides(["n=7", "t=2", "flag=true", "ids=[4,5]", "name=7", "out=x", "need=1"], allowed)
    assert o == {"n": 7, "t": 2.0, "flag": True, "ids": [4, 5], "name": 7, "out": "x", "need": 1}
    assert isinstance(o["t"], float)
    for bad, needle in [
        (["n=abc", "need=1"], "n must be an int"),
        (["n=2.5", "need=1"], "n must be an int"),
        (["flag=maybe", "need=1"], "flag must be a bool"),
        (["t=true", "need=1"], "t must be a float"),
        (["n=null", "need=1"], "n=null"),
        (["n=1", "n=2", "need=1"], "more than once"),
        ([], "missing required key(s): ['need']"),
        (["bogus=1", "need=1"], "unknown key(s) ['bogus']"),
        (["n"], "expected key=value"),
    ]:
        with pytest.raises(ConfigError) as info:
            parse_overrides(bad, allowed)
        assert needle in str(info.value) and "\n" not in str(info.value), (bad, str(info.value))
    assert parse_overrides(["n=null"], {"n": 3}, nullable={"n"}) == {"n": None}
    with pytest.raises(HelpRequested) as req:
        parse_overrides(["n=1", "--help"], allowed, command="demo")
    assert req.value.usage.startswith("usage: towerbench demo") and "need" in req.value.usage
    assert req.value.allowed == allowed


def test_cli_and_bench_do_not_import_each_other() -> None:
    """``parse_overrides`` lives in the leaf ``towerbench.args``: no cli <-> bench import cycle."""
    import ast

    import towerbench

    root = Path(towerbench.__file__).parent
    offenders = []
    for path in root.rglob("*.py"):
        if path.name == "cli.py" and path.parent == root:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "towerbench.cli":
                offenders.append(str(path.relative_to(root)))
    assert offenders == []
    args_src = (root / "args.py").read_text()
    assert "import towerbench" not in args_src.replace("from towerbench.errors", "")


def test_export_rejects_a_mistyped_value(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "region=2", "out=x", "margin=wide"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "margin='wide'" in err and "float" in err


def test_format_command_reads_back_through_parse_overrides() -> None:
    from towerbench.args import format_command, parse_overrides

    allowed = {"steps": 10, "seeds": [0], "names": ["a"], "out": None, "flag": False, "t": 0.5}
    values = {"steps": 7, "seeds": [0, 1, 2], "names": ["ppo", "sac"], "out": "x/y", "flag": True, "t": 0.25}
    line = format_command("demo", values)
    assert line == "towerbench demo steps=7 seeds=[0,1,2] names=[ppo,sac] out=x/y flag=true t=0.25"
    assert parse_overrides(line.split()[2:], allowed) == values
    assert format_command("demo", {**allowed, "steps": 3}, allowed) == "towerbench demo steps=3"


# --------------------------------------------------------------------------- one style for every command
def test_every_command_is_in_the_usage_and_answers_help_in_one_format(capsys: pytest.CaptureFixture[str]) -> None:
    from towerbench.cli import COMMANDS, USAGE, command_keys

    listed = [line.split()[0] for line in USAGE.splitlines() if line.startswith("  ")]
    assert sorted(listed) == sorted(COMMANDS)
    for cmd in ("rl-baselines", "env-speed", "tune", "export"):
        assert main([cmd, "--help"]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: towerbench {cmd} [key=value ...]\n\nkeys (YAML values"), out
        keys = command_keys(cmd)
        assert keys is not None and all(f"\n  {k} " in out for k in keys), (cmd, out)
    assert "default [0,1,2]" in (main(["rl-baselines", "-h"]), capsys.readouterr().out)[1]  # as it is typed


def test_no_argparse_in_the_package() -> None:
    """Sub-commands read ``key=value`` through towerbench.args; no module parses ``--flags`` of its own."""
    import towerbench

    root = Path(towerbench.__file__).parent
    assert [str(p.relative_to(root)) for p in root.rglob("*.py") if "import argparse" in p.read_text()] == []


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["rl-baselines", "seeds=[a]"], "seeds must be a non-empty list of integers"),
        (["rl-baselines", "baselines=[ppo,dqn]"], "choose from ['ppo', 'sac', 'sac_her']"),
        (["rl-baselines", "steps=0"], "steps must be >= 1"),
        (["rl-baselines", "--steps", "10"], "expected key=value"),
        (["env-speed", "vector=[0]"], "vector must be a list of worker counts >= 1"),
        (["env-speed", "steps=abc"], "steps must be an int"),
        (["tune", "regions=[a]"], "regions must be a non-empty list of region ids"),
        (["tune", "seeds=0"], "seeds must be an integer >= 1"),
    ],
)
def test_new_commands_reject_bad_values_in_one_line(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("towerbench: error:") and needle in err and err.count("\n") == 1, err


def test_rl_baselines_report_only_quotes_its_own_command(tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert main(["rl-baselines", "report_only=true", f"runs={tmp_path / 'runs'}", f"out={out}", "steps=500"]) == 0
    text = (out / "README.md").read_text()
    assert f"Regenerate: `towerbench rl-baselines steps=500 seeds=[0,1,2] eval_freq=1000 out={out}`" in text
    assert "| ppo | — | 0 (not run) |" in text


def test_env_speed_prints_steps_per_second() -> None:
    import io

    from towerbench.training.env_speed import env_speed_main

    buf = io.StringIO()
    assert env_speed_main(["steps=30", "repeats=1", "region=1"], out=buf) == 0
    text = buf.getvalue()
    assert text.startswith("random actions, 30 steps x 1 alternating repeats, one process:\n")
    rate = float(text.split("TowerArm-v0")[1].split("median")[1].split("steps/s")[0])
    assert rate > 0


def test_completion_offers_each_commands_keys(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    for line, expected in [
        ("towerbench env-speed ", {"steps=", "repeats=", "region=", "vector=", "exact=", "profile="}),
        ("towerbench rl-baselines se", {"seeds="}),
        ("towerbench en", {"env-speed"}),
    ]:
        monkeypatch.setenv("COMP_LINE", line)
        assert main(["-sc", "query=bash"]) == 0
        assert set(capsys.readouterr().out.split()) == expected, line
