"""``towerbench train`` (:mod:`towerbench.training.sb3`): config composition and validation, ``--help``, SB3 runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from towerbench.cli import main
from towerbench.errors import ConfigError
from towerbench.queries.model import load_queries, save_queries
from towerbench.training.sb3 import compose_config, model_kwargs, train, train_main


def _query_file(tmp_path: Path, n: int | None = None) -> str:
    """A query file holding (the first ``n`` of) the frozen region-2 set (exercises the ``query_file`` path)."""
    return str(save_queries(2, load_queries(2)[:n], tmp_path / "queries"))


@pytest.mark.parametrize("command", ["train", "train-sampler", "eval-sampler"])
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_prints_usage_and_exits_0(command: str, flag: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, flag]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: towerbench {command} [key=value ...]")
    assert ("+algo_kwargs.NAME=VALUE" in out) == (command == "train")
    assert "seed" in out


def test_compose_defaults_and_overrides() -> None:
    cfg = compose_config(["algo=td3", "region=1", "+algo_kwargs.verbose=1", "net_arch=[64,64]"])
    assert cfg["algo"] == "td3" and cfg["region"] == 1 and "region1" in cfg["out"]
    assert cfg["algo_kwargs"] == {"verbose": 1} and cfg["net_arch"] == [64, 64]
    assert compose_config(["region=region3"])["region"] == 3
    assert compose_config([])["region"] == 2


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("algo=dqn", "unknown algo 'dqn'; choose one of sac, td3, ppo"),
        ("env=CartPole-v1", "unknown env 'CartPole-v1'; choose one of TowerArm-v0"),
        ("region=9", "unknown region 9; valid regions: 1"),
        ("no_such_key=1", "unknown key 'no_such_key'; known keys: algo, env"),
        ("algo_kwargs.verbose=1", r"add it with \+algo_kwargs.verbose=VALUE"),
        ("total_timesteps=abc", "total_timesteps must be a positive integer, got 'abc'"),
        ("total_timesteps=2.5", "total_timesteps must be a positive integer, got 2.5"),
        ("seed=-1", "seed must be a non-negative integer"),
        ("margin=nan", "margin must be a finite number >= 0"),
        ("her=maybe", "her must be true or false, got 'maybe'"),
        ("control_mode=torque", "unknown control_mode 'torque'"),
        ("reward_type=shaped", "unknown reward_type 'shaped'"),
        ("learning_rate=0", "learning_rate must be a positive number"),
        ("gamma=1.5", r"gamma must be a number in \[0, 1\]"),
        ("n_steps=1", "n_steps must be an integer >= 2"),
        ("net_arch=[64,-1]", "net_arch must be a non-empty list"),
        ("train_queries=no/such/file.json", "train_queries must be one of all, train, test or an existing query file"),
        ("n_envs=0", "n_envs must be a positive integer, got 0"),
        ("vec_env=ray", "unknown vec_env 'ray'; choose one of auto, subproc, dummy"),
        ("eval_freq=-1", r"eval_freq must be a non-negative integer \(0: off\)"),
        ("collision=approx", "unknown collision 'approx'; choose one of fast, exact"),
        ("--verbose", r"unknown option\(s\) \['--verbose'\]"),
        ("region=1,2", "invalid train config: Ambiguous value for argument 'region=1,2'"),
    ],
)
def test_compose_rejects_bad_input_in_one_line(override: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as caught:
        compose_config([override])
    assert "\n" not in str(caught.value)


def test_cli_bad_input_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "algo=dqn"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["towerbench: error: unknown algo 'dqn'; choose one of sac, td3, ppo"]


def test_user_algo_kwargs_override_defaults() -> None:
    cfg = compose_config(["algo=ppo", "n_steps=64", "learning_starts=5"])
    kw = model_kwargs(cfg, goal_env=False)
    assert kw == {"seed": 0, "device": "cpu", "verbose": 0, "n_steps": 64}  # learning_starts is off-policy only
    cfg = compose_config(["algo=ppo", "+algo_kwargs.verbose=1", "+algo_kwargs.seed=3", "+algo_kwargs.ent_coef=0.01"])
    kw = model_kwargs(cfg, goal_env=False)
    assert kw["verbose"] == 1 and kw["seed"] == 3 and kw["ent_coef"] == 0.01


def test_tiny_ppo_run_with_verbose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A few hundred PPO steps through ``train_main``: ``+algo_kwargs.verbose=1`` reaches SB3, outputs written."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    qfile = _query_file(tmp_path, n=2)
    out = tmp_path / "run"
    rc = train_main([
        "algo=ppo", "total_timesteps=128", "n_steps=64", "batch_size=32", "max_episode_steps=16",
        f"train_queries={qfile}", f"eval_queries={qfile}", "progress=false", "seed=1", f"out={out}",
        "+algo_kwargs.verbose=1", "+algo_kwargs.n_epochs=1",
    ])  # fmt: skip
    assert rc == 0
    assert "Using cpu device" in capsys.readouterr().out  # SB3 prints it only with verbose >= 1
    ev = json.loads((out / "eval.json").read_text())
    assert ev["algo"] == "ppo" and ev["region"] == 2 and ev["total_timesteps"] == 128
    assert ev["n_episodes"] == len(ev["episodes"]) == 2
    assert all(1 <= e["length"] <= 16 for e in ev["episodes"]) and np.isfinite(ev["mean_return"])
    model = PPO.load(out / "model.zip", device="cpu")
    assert model.observation_space.shape == (23,) and model.n_epochs == 1


def test_vectorized_ppo_writes_logs_eval_and_loadable_checkpoint(tmp_path: Path) -> None:
    """PPO on two subprocess envs for a few thousand steps: SB3 logs, Monitor files, evaluations.npz, checkpoints."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from towerbench.training import sb3

    qfile = _query_file(tmp_path, n=3)
    out = tmp_path / "vec"
    cfg = compose_config([
        "algo=ppo", "n_envs=2", "total_timesteps=2048", "n_steps=256", "batch_size=128", "max_episode_steps=32",
        f"train_queries={qfile}", f"eval_queries={qfile}", "eval_freq=1024", "checkpoint_freq=1024",
        "progress=false", "seed=2", f"out={out}", "+algo_kwargs.n_epochs=1",
    ])  # fmt: skip
    assert sb3._vec_env_class(cfg) is SubprocVecEnv
    ev = train(cfg)
    assert ev["n_envs"] == 2 and ev["timesteps_done"] == 2048 and "csv" in ev["log_formats"]
    header = (out / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"time/total_timesteps", "rollout/ep_rew_mean", "eval/mean_reward"} <= set(header)
    assert sorted(p.name for p in (out / "monitor").iterdir()) == ["0.monitor.csv", "1.monitor.csv"]
    evals = np.load(out / "evaluations.npz")
    np.testing.assert_array_equal(evals["timesteps"], [1024, 2048])
    assert evals["results"].shape == evals["successes"].shape == (2, 3)  # one episode per held-out query
    ckpts = sorted((out / "checkpoints").glob("model_*_steps.zip"))
    assert [c.name for c in ckpts] == ["model_1024_steps.zip", "model_2048_steps.zip"]
    model = PPO.load(ckpts[0], device="cpu")
    assert model.observation_space.shape == (23,) and model.n_steps == 256
    assert (out / "best_model.zip").is_file() and (out / "eval.json").is_file()


def test_eval_env_cycles_through_every_held_out_query() -> None:
    """Consecutive option-less resets of the eval env walk the pool in order (each query once per evaluation)."""
    import gymnasium as gym

    from towerbench.training.sb3 import _query_cycle

    env = _query_cycle(gym.make("TowerArm-v0", queries=[0, 1, 2]))
    try:
        seen = [env.reset(seed=0)[1]["query"] for _ in range(5)]
        assert seen == [0, 1, 2, 0, 1]
        assert env.reset(options={"query": 2})[1]["query"] == 2  # an explicit query is kept
    finally:
        env.close()


def test_unknown_algo_kwarg_is_config_error(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    cfg = compose_config(["algo=ppo", "+algo_kwargs.no_such_setting=1", f"out={tmp_path / 'bad'}", "progress=false"])
    with pytest.raises(ConfigError, match="bad settings for ppo: .*no_such_setting"):
        train(cfg)


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "env", "steps"), [("sac", "TowerArm-v0", 2000), ("ppo", "TowerArm-v0", 2048)])
def test_train_main_writes_model_and_eval(tmp_path: Path, algo: str, env: str, steps: int) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO, SAC

    qfile = _query_file(tmp_path)
    out = tmp_path / "run"
    rc = train_main([
        f"algo={algo}", f"env={env}", f"total_timesteps={steps}", f"out={out}", "max_episode_steps=50",
        f"train_queries={qfile}", f"eval_queries={qfile}", "progress=false", "seed=1",
    ])  # fmt: skip
    assert rc == 0
    assert (out / "model.zip").is_file() and (out / "config.yaml").is_file()
    ev = json.loads((out / "eval.json").read_text())
    assert ev["algo"] == algo and ev["total_timesteps"] == steps
    assert ev["n_episodes"] == len(ev["episodes"]) >= 1
    assert 0.0 <= ev["success_rate"] <= 1.0
    assert np.isfinite(ev["mean_return"])
    assert all(1 <= e["length"] <= 50 for e in ev["episodes"])
    model = {"sac": SAC, "ppo": PPO}[algo].load(out / "model.zip", device="cpu")
    assert model.observation_space.shape == (23,)


@pytest.mark.slow
def test_train_goal_env_with_her(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    qfile = _query_file(tmp_path)
    out = tmp_path / "her"
    rc = train_main([
        "algo=sac", "env=TowerArmGoal-v0", "total_timesteps=300", f"out={out}", "max_episode_steps=50",
        f"train_queries={qfile}", f"eval_queries={qfile}", "progress=true",
    ])  # fmt: skip
    assert rc == 0
    ev = json.loads((out / "eval.json").read_text())
    assert ev["env"] == "TowerArmGoal-v0" and (out / "model.zip").is_file()


def test_baselines_report_lists_exactly_the_finished_runs(tmp_path: Path) -> None:
    """The baselines report is built from run directories: curves per evaluation, a table row per baseline."""
    from towerbench.training.baselines import BASELINES, report, run_overrides

    runs = tmp_path / "runs"
    for seed, succ in ((0, [[0, 0], [1, 0]]), (1, [[0, 1], [1, 1]])):
        run = runs / "sac" / f"seed{seed}"
        run.mkdir(parents=True)
        np.savez(
            run / "evaluations.npz", timesteps=np.array([100, 200]), results=np.zeros((2, 2)),
            ep_lengths=np.full((2, 2), 50), successes=np.array(succ, bool),
        )  # fmt: skip
        summary = {
            "env": "TowerArm-v0", "reward_type": None, "timesteps_done": 200, "success_rate": succ[-1][0] / 2 + 0.25,
            "collision_rate": 0.0, "mean_final_distance": 0.1, "n_episodes": 2, "train_time_s": 10.0,
            "train_steps_per_s": 20.0,
        }  # fmt: skip
        (run / "eval.json").write_text(json.dumps(summary))
    (runs / "ppo" / "seed0").mkdir(parents=True)  # unfinished: no eval.json, not reported
    out = tmp_path / "report"
    finals = report(runs, out, "cmd")
    assert [(r["baseline"], r["seed"]) for r in finals] == [("sac", 0), ("sac", 1)]
    curves = (out / "curves.csv").read_text().splitlines()
    assert curves[0] == "baseline,seed,timesteps,success_rate,mean_return,mean_length" and len(curves) == 5
    assert curves[2].startswith("sac,0,200,0.5,")
    table = (out / "README.md").read_text()
    assert "| sac | TowerArm-v0 (dense) | 0, 1 | 200 | 75.0 % ± 0.0 |" in table
    assert "| ppo | — | 0 (not run) |" in table and (out / "learning_curves.png").stat().st_size > 1000
    assert set(BASELINES) == {"ppo", "sac", "sac_her"}
    over = run_overrides("sac_her", 2, 5000, 1000, tmp_path / "x")
    cfg = compose_config(over)
    assert cfg["env"] == "TowerArmGoal-v0" and cfg["her"] and cfg["seed"] == 2 and cfg["eval_queries"] == "test"
