"""``towerbench train``: a short SB3 run through ``train_main`` writes a model and a held-out evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from towerbench.envs.train import compose_config, train_main  # noqa: E402

from towerbench.errors import ConfigError, TowerbenchError  # noqa: E402
from towerbench.queries import save_queries  # noqa: E402


def _query_file(tmp_path: Path) -> str:
    """A query file holding the frozen region-2 set (exercises the ``query_file`` path)."""
    from towerbench.queries import load_queries

    return str(save_queries(2, load_queries(2), tmp_path / "queries"))


def test_compose_rejects_bad_overrides() -> None:
    with pytest.raises(ConfigError):
        compose_config(["algo=dqn"])
    with pytest.raises(ConfigError):
        compose_config(["no_such_key=1"])
    with pytest.raises(TowerbenchError):
        compose_config(["region=9"])
    cfg = compose_config(["algo=td3", "region=1"])
    assert cfg["algo"] == "td3" and cfg["region"]["id"] == 1 and "region1" in cfg["out"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "env", "steps"), [("sac", "TowerArm-v0", 2000), ("ppo", "TowerArm-v0", 2048)]
)
def test_train_main_writes_model_and_eval(tmp_path: Path, algo: str, env: str, steps: int) -> None:
    from stable_baselines3 import PPO, SAC

    qfile = _query_file(tmp_path)
    out = tmp_path / "run"
    rc = train_main([
        f"algo={algo}", f"env={env}", f"total_timesteps={steps}", f"out={out}", "max_episode_steps=50",
        f"train_queries={qfile}", f"eval_queries={qfile}", "progress=false", "seed=1",
    ])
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
    qfile = _query_file(tmp_path)
    out = tmp_path / "her"
    rc = train_main([
        "algo=sac", "env=TowerArmGoal-v0", "total_timesteps=300", f"out={out}", "max_episode_steps=50",
        f"train_queries={qfile}", f"eval_queries={qfile}", "progress=true",
    ])
    assert rc == 0
    ev = json.loads((out / "eval.json").read_text())
    assert ev["env"] == "TowerArmGoal-v0" and (out / "model.zip").is_file()
