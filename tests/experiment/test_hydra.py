"""``towerbench run`` as Hydra means it: user config dirs, search path, completion, help, logging, errors.

The planners and problems come from the throw-away plugin of ``toy_plugin.py`` (toy problems, fast);
subprocess tests run the installed console script where exit codes and stderr matter.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from toy_plugin import FACTORY

import towerbench
from towerbench.cli import COMMANDS, main

FAST = ["queries=[0]", "runs=1", "time_limit=1", "record=false", "progress=false", FACTORY]


@pytest.fixture
def user_conf(tmp_path: Path) -> Path:
    """A user's config dir with its own planner config: an existing planner under another name."""
    d = tmp_path / "my_conf"
    (d / "planner").mkdir(parents=True)
    (d / "planner" / "my.yaml").write_text("name: toy_line\nparams:\n  samples: 7\n")
    return d


def towerbench_cli(args: list[str], cwd: Path, plugin: Path, **env: str) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("towerbench", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    assert exe is not None, "the towerbench console script is not installed"
    full_env = {**os.environ, "PYTHONPATH": str(plugin), **env}
    full_env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([exe, *args], cwd=cwd, env=full_env, capture_output=True, text=True, timeout=300)


def stderr_lines(text: str) -> list[str]:
    """Non-empty stderr lines, without PyBullet's import banner."""
    return [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("pybullet build time")]


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


# --------------------------------------------------------------------------- user configs
def test_config_dir_planner_shows_in_help_and_runs(tmp_path: Path, plugin_dir: Path, user_conf: Path) -> None:
    out = tmp_path / "out"
    proc = towerbench_cli(["run", "--config-dir", str(user_conf), "--help"], tmp_path, plugin_dir)
    assert proc.returncode == 0, proc.stderr
    groups = next(ln for ln in proc.stdout.splitlines() if ln.startswith("planner:"))
    assert "my" in [g.strip() for g in groups.removeprefix("planner:").split(",")]
    proc = towerbench_cli(
        ["run", "--config-dir", str(user_conf), "planner=my", "region=2", *FAST, f"hydra.run.dir={out}"],
        tmp_path,
        plugin_dir,
    )
    assert proc.returncode == 0, proc.stderr
    (rec,) = read_jsonl(out / "results.jsonl")
    assert (rec["planner"], rec["region"], rec["planner_params"]) == ("toy_line", 2, {"samples": 7})


def test_searchpath_planner_runs(in_process_plugin: Path, user_conf: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["run", f"hydra.searchpath=[file://{user_conf}]", "planner=my", "planner.params.samples=9", "region=1"]
    assert main([*args, *FAST, f"hydra.run.dir={out}"]) == 0
    (rec,) = read_jsonl(out / "results.jsonl")
    assert (rec["planner"], rec["region"], rec["planner_params"]) == ("toy_line", 1, {"samples": 9})


def test_cfg_job_shows_the_composed_config(in_process_plugin: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--cfg", "job", "planner=toy_line", "region=3", "planner.params.samples=5"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^region: 3$", out, flags=re.M) and "samples: 5" in out and "hydra:" not in out


# --------------------------------------------------------------------------- planner configs
def test_planner_configs_come_from_the_classes(in_process_plugin: Path) -> None:
    """The one check that planner configs and classes agree: the ``planner`` group is the ConfigStore's
    nodes of every installed planner (own and plugin), each the class's resolved defaults, and the
    package ships no second copy (``conf/planner/*.yaml``) that could drift from them."""
    from hydra import compose, initialize_config_module
    from hydra.core.config_store import ConfigStore

    from towerbench.experiment.config import register_configs
    from towerbench.planner import available_planners, get_planner_class
    from towerbench.resources import conf_dir

    assert not list(conf_dir().glob("planner/*.yaml"))
    register_configs()
    names = available_planners()
    assert {"bbirrt", "ompl_rrt_connect", "learned", "toy_line", "toy_crash"} <= set(names)
    assert {f"{name}.yaml" for name in names} <= set(ConfigStore.instance().list("planner"))
    with initialize_config_module("towerbench.conf", version_base="1.3"):
        assert compose("run").planner.name == "bbirrt"  # conf/run.yaml's default
        for name in names:
            planner = compose("run", overrides=[f"planner={name}"]).planner
            assert planner.name == name and dict(planner.params) == get_planner_class(name)().params, name


def _override_value(value: Any) -> str:
    return "null" if value is None else json.dumps(value)


def test_every_planner_param_can_be_overridden(in_process_plugin: Path) -> None:
    """``planner.params.<key>=<value>`` composes for every key of every planner and validates back."""
    from hydra import compose, initialize_config_module

    from towerbench.experiment.config import register_configs, validate
    from towerbench.planner import available_planners, get_planner_class

    register_configs()
    with initialize_config_module("towerbench.conf", version_base="1.3"):
        for name in available_planners():
            defaults = get_planner_class(name)().params
            overrides = [f"planner.params.{k}={_override_value(v)}" for k, v in defaults.items()]
            cfg = compose("run", overrides=[f"planner={name}", "region=1", *overrides])
            assert validate(cfg).planner_params == defaults, name
        cfg = compose("run", overrides=["planner=ompl_rrt", "planner.params.goal_bias=0.2", "region=1"])
        assert validate(cfg).planner_params == {**get_planner_class("ompl_rrt").defaults, "goal_bias": 0.2}


# --------------------------------------------------------------------------- errors
def test_bad_value_in_a_joblib_sweep_is_one_line(tmp_path: Path, plugin_dir: Path) -> None:
    sweep = tmp_path / "sweep"
    proc = towerbench_cli(
        [
            "run",
            "-m",
            "planner=toy_line",
            "planner.params.samples=5,abc",
            "region=1",
            *FAST,
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            f"hydra.sweep.dir={sweep}",
        ],
        tmp_path,
        plugin_dir,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in stderr_lines(proc.stderr) if "error" in ln.lower()]
    assert len(errors) == 1 and errors[0].startswith("towerbench: error:") and "samples='abc'" in errors[0]
    assert not (sweep / "1_toy_line_region1" / "results.jsonl").exists()  # the bad job ran no trial


def test_composition_errors_are_one_line_without_traceback(tmp_path: Path, plugin_dir: Path) -> None:
    proc = towerbench_cli(["run", "planner=toy_lin", "region=1", FACTORY], tmp_path, plugin_dir)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    (line,) = stderr_lines(proc.stderr)
    assert line.startswith("towerbench: error: unknown planner 'toy_lin'; did you mean toy_line"), line


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("time_limit=abc", "time_limit=abc"),
        ("planner=2", "Config group override must be a string"),
        ("queries=[0,x]", "queries=[0,x]"),
        ("stop_at_first=perhaps", "stop_at_first=perhaps"),
        ("seed=1.5", "seed=1.5"),
    ],
)
def test_typed_values_are_checked(
    override: str, needle: str, in_process_plugin: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "planner=toy_line", "region=1", FACTORY, override, f"hydra.run.dir={tmp_path}"]) == 2
    lines = stderr_lines(capfd.readouterr().err)
    assert len(lines) == 1 and lines[0].startswith("towerbench: error:") and needle in lines[0], lines


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("runs", 2.5, "runs must be an integer"),
        ("seed", True, "seed must be an integer"),
        ("execute", "maybe", "execute must be true or false"),
        ("time_limit", "abc", "time_limit must be > 0"),
        ("queries", [0, True], "queries must be a list of query indices"),
        ("queries", "0", "queries must be a list of query indices"),
        ("region", 7, "unknown region 7"),
        ("margin", float("nan"), "margin must be a finite distance"),
    ],
)
def test_validate_rejects_wrong_types(in_process_plugin: Path, key: str, value: Any, needle: str) -> None:
    from towerbench.errors import TowerbenchError
    from towerbench.experiment.config import validate

    base = {"planner": {"name": "toy_line", "params": {}}, "region": 1, "problem_factory": "toy"}
    validate(base)  # the base itself is fine
    with pytest.raises(TowerbenchError, match=re.escape(needle)):
        validate({**base, key: value})


def test_run_spec_is_derived_from_the_run_config(in_process_plugin: Path) -> None:
    import dataclasses

    from towerbench.experiment.config import RunConfig, RunSpec, validate

    config = dataclasses.fields(RunConfig)
    assert config[0].name == "planner"
    # one declaration of a run setting: the spec has the config's, in order, with its defaults
    assert [(f.name, f.default) for f in dataclasses.fields(RunSpec)] == [
        ("planner", dataclasses.MISSING),
        ("planner_params", dataclasses.MISSING),
        *((f.name, f.default) for f in config[1:]),
    ]
    spec = validate({"planner": {"name": "toy_line"}, "problem_factory": "toy"})
    assert spec == RunSpec(planner="toy_line", planner_params={"samples": 4000}, problem_factory="toy")
    # made directly, a spec resolves its planner's parameters too (the runner uses them as they are)
    direct = RunSpec(planner="toy_line", planner_params={}, problem_factory="toy")
    assert direct.planner_params == {"samples": 4000} and dataclasses.replace(direct, seed=3).planner_params == {
        "samples": 4000
    }


# --------------------------------------------------------------------------- help, completion, logging
@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_every_subcommand_answers_help(cmd: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([cmd, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: towerbench {cmd}"), out[:200]


def test_help_flag_short_form_and_help_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["show", "-h"]) == 0 and "width" in capsys.readouterr().out
    assert main(["help", "export"]) == 0 and "out" in capsys.readouterr().out


def test_shell_completion(tmp_path: Path, plugin_dir: Path) -> None:
    proc = towerbench_cli(["run", "-sc", "install=bash"], tmp_path, plugin_dir)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"complete .*-F hydra_bash_completion towerbench$", proc.stdout.strip())
    # what the installed function runs on <TAB>: the program itself, with the typed line in COMP_LINE
    for line, expected in [
        ("towerbench run planner=bas", {"planner=bas_rrt_star_connect"}),
        ("towerbench run planner=toy_l", {"planner=toy_line"}),
        ("towerbench ru", {"run"}),
        ("towerbench export ", {"region=", "out=", "climb=", "margin="}),
    ]:
        proc = towerbench_cli(["-sc", "query=bash"], tmp_path, plugin_dir, COMP_LINE=line, COMP_POINT=str(len(line)))
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
        assert set(proc.stdout.split()) == expected, (line, proc.stdout)


def test_info_prints_each_line_once(tmp_path: Path, plugin_dir: Path) -> None:
    proc = towerbench_cli(["run", "--info"], tmp_path, plugin_dir)
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout + proc.stderr
    assert text.count("Installed Hydra Plugins") == 1 and len(re.findall(r"^Hydra \d", text, flags=re.M)) == 1
    assert "Traceback" not in text


def test_no_private_hydra_api() -> None:
    root = Path(towerbench.__file__).parent
    users = [str(p.relative_to(root)) for p in root.rglob("*.py") if "hydra._internal" in p.read_text()]
    assert users == []
