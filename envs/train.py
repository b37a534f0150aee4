"""``towerbench train``: train a stable-baselines3 agent on a towerbench env, evaluate it on held-out queries.

The configuration is ``conf/train.yaml`` composed with Hydra (``key=value`` overrides). torch and
stable-baselines3 (the ``rl`` extra) are imported only here, inside :func:`train_main`, so the core and the
environments work without them. Outputs in ``out``: ``model.zip``, ``eval.json``, ``config.yaml``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerbench.errors import ConfigError
from towerbench.resources import conf_dir

log = logging.getLogger(__name__)

ALGOS = ("sac", "td3", "ppo")
OFF_POLICY = ("sac", "td3")
#: Config keys passed to the algorithm's constructor when not null.
ALGO_KEYS = ("learning_rate", "batch_size", "gamma", "learning_starts", "buffer_size", "n_steps")


def compose_config(overrides: Sequence[str]) -> dict[str, Any]:
    """``conf/train.yaml`` with ``overrides`` applied, resolved to plain containers and validated.

    Raises:
        ConfigError: Malformed or unknown overrides, or invalid values.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from towerbench.bench.app import quote_group_ints, user_error

    try:
        with initialize_config_dir(
            config_dir=str(conf_dir()), version_base="1.3", job_name="towerbench_train"
        ):
            cfg = compose("train", overrides=quote_group_ints(overrides))
        out = OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException, ValueError) as err:
        raise user_error(err) from err
    assert isinstance(out, dict)
    validate_config(out)
    return out


def validate_config(cfg: dict[str, Any]) -> None:
    """Raise :class:`ConfigError` for values the run cannot use (Hydra does not check them)."""
    from towerbench.envs.registration import towerbench_env_ids

    if cfg["algo"] not in ALGOS:
        raise ConfigError(f"unknown algo {cfg['algo']!r}; choose one of {ALGOS}")
    if cfg["env"] not in towerbench_env_ids():
        raise ConfigError(f"unknown env {cfg['env']!r}; choose one of {towerbench_env_ids()}")
    for key in ("total_timesteps", "max_episode_steps", "eval_repeats"):
        if not isinstance(cfg[key], int) or isinstance(cfg[key], bool) or cfg[key] < 1:
            raise ConfigError(f"{key} must be a positive integer, got {cfg[key]!r}")
    if not isinstance(cfg["seed"], int):
        raise ConfigError(f"seed must be an integer, got {cfg['seed']!r}")
    if not isinstance(cfg["algo_kwargs"], dict):
        raise ConfigError("algo_kwargs must be a mapping")
    if not cfg.get("out"):
        raise ConfigError("out (the output directory) must be set")


def _env_kwargs(cfg: dict[str, Any], queries: str) -> dict[str, Any]:
    kw: dict[str, Any] = {
        "region": cfg["region"]["id"],
        "control_mode": cfg["control_mode"],
        "margin": float(cfg["margin"]),
        "queries": queries,
        "max_episode_steps": int(cfg["max_episode_steps"]),
    }
    if cfg.get("reward_type") is not None:
        kw["reward_type"] = cfg["reward_type"]
    return kw


def _progress_callback(total: int) -> Any:
    """An SB3 callback drawing a tqdm bar over ``total`` steps (SB3's own bar needs ``rich``)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TqdmCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.bar: Any = None

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="train", unit="step", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def build_model(cfg: dict[str, Any], env: Any) -> Any:
    """The SB3 model for ``cfg`` on the vectorized ``env`` (CPU; HER for a goal env with sac/td3)."""
    from gymnasium import spaces
    from stable_baselines3 import PPO, SAC, TD3, HerReplayBuffer

    algo = cfg["algo"]
    cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[algo]
    kwargs: dict[str, Any] = {k: cfg[k] for k in ALGO_KEYS if cfg.get(k) is not None}
    if algo in OFF_POLICY:
        kwargs.pop("n_steps", None)
    else:
        for k in ("learning_starts", "buffer_size"):
            kwargs.pop(k, None)
    if cfg.get("net_arch") is not None:
        kwargs["policy_kwargs"] = {"net_arch": list(cfg["net_arch"])}
    kwargs.update(cfg["algo_kwargs"])
    goal_env = isinstance(env.observation_space, spaces.Dict)
    if goal_env and algo in OFF_POLICY and cfg["her"]:
        kwargs.setdefault("replay_buffer_class", HerReplayBuffer)
        kwargs.setdefault(
            "replay_buffer_kwargs",
            {"n_sampled_goal": int(cfg["n_sampled_goal"]), "goal_selection_strategy": "future"},
        )
        # HER samples only finished episodes: wait for two before learning
        kwargs.setdefault("learning_starts", 2 * int(cfg["max_episode_steps"]))
    policy = "MultiInputPolicy" if goal_env else "MlpPolicy"
    try:
        return cls(policy, env, seed=int(cfg["seed"]), device="cpu", verbose=0, **kwargs)
    except TypeError as err:
        raise ConfigError(f"bad settings for {algo}: {err}") from err


def evaluate(model: Any, cfg: dict[str, Any]) -> dict[str, Any]:
    """Run the deterministic policy once per held-out query (× ``eval_repeats``); success rate and returns."""
    import gymnasium as gym

    env = gym.make(cfg["env"], **_env_kwargs(cfg, cfg["eval_queries"]))
    episodes = []
    try:
        pool = env.unwrapped.queries
        for rep in range(int(cfg["eval_repeats"])):
            for k in range(len(pool)):
                obs, info = env.reset(seed=int(cfg["seed"]) + 1_000_003 * (rep + 1) + k, options={"query": k})
                ret, length, done, collided = 0.0, 0, False, False
                while not done:
                    action, _ = model.predict(obs, deterministic=True)
                    obs, reward, terminated, truncated, info = env.step(action)
                    ret += float(reward)
                    length += 1
                    collided |= bool(info["collision"])
                    done = terminated or truncated
                episodes.append(
                    {
                        "query": k,
                        "query_id": int(pool[k].id),
                        "repeat": rep,
                        "return": ret,
                        "length": length,
                        "success": bool(info["is_success"]),
                        "collision": collided,
                        "final_distance": float(info["distance"]),
                    }
                )
    finally:
        env.close()
    returns = np.array([e["return"] for e in episodes])
    return {
        "n_episodes": len(episodes),
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "collision_rate": float(np.mean([e["collision"] for e in episodes])),
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_length": float(np.mean([e["length"] for e in episodes])),
        "mean_final_distance": float(np.mean([e["final_distance"] for e in episodes])),
        "episodes": episodes,
    }


def train(cfg: dict[str, Any]) -> dict[str, Any]:
    """Train, save ``model.zip`` and ``eval.json`` into ``cfg["out"]``; return the evaluation summary."""
    try:
        import gymnasium as gym
        import torch
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.utils import set_random_seed
    except ImportError as err:
        raise ConfigError(f"training needs the 'rl' extra (pip install 'towerbench[rl]'): {err}") from err

    import towerbench  # noqa: F401  (registers the envs)

    torch.set_num_threads(1)
    set_random_seed(int(cfg["seed"]))
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    from omegaconf import OmegaConf

    OmegaConf.save(OmegaConf.create(cfg), out / "config.yaml")

    env_kwargs = _env_kwargs(cfg, cfg["train_queries"])
    max_steps = env_kwargs.pop("max_episode_steps")
    venv = make_vec_env(
        lambda: gym.make(cfg["env"], max_episode_steps=max_steps, **env_kwargs),
        n_envs=1,
        seed=int(cfg["seed"]),
    )
    try:
        model = build_model(cfg, venv)
        callback = _progress_callback(int(cfg["total_timesteps"])) if cfg["progress"] else None
        t0 = time.perf_counter()
        model.learn(total_timesteps=int(cfg["total_timesteps"]), callback=callback)
        train_s = time.perf_counter() - t0
        model.save(out / "model.zip")
    finally:
        venv.close()
    t1 = time.perf_counter()
    result = evaluate(model, cfg)
    summary = {
        "env": cfg["env"],
        "algo": cfg["algo"],
        "region": cfg["region"]["id"],
        "seed": int(cfg["seed"]),
        "control_mode": cfg["control_mode"],
        "reward_type": cfg.get("reward_type"),
        "total_timesteps": int(cfg["total_timesteps"]),
        "train_time_s": train_s,
        "train_steps_per_s": int(cfg["total_timesteps"]) / max(train_s, 1e-9),
        "eval_time_s": time.perf_counter() - t1,
        "eval_queries": cfg["eval_queries"],
        "torch_version": torch.__version__,
        **result,
    }
    (out / "eval.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def train_main(argv: Sequence[str]) -> int:
    """Entry of ``towerbench train key=value ...``; returns the exit status (0 on success).

    Raises:
        ConfigError: Bad overrides or missing ``rl`` extra (the CLI prints it and exits 2).
    """
    cfg = compose_config(argv)
    summary = train(cfg)
    log.info(
        "%s on %s region %s: success %.0f %% over %d held-out episodes, mean return %.2f; wrote %s",
        cfg["algo"],
        cfg["env"],
        cfg["region"]["id"],
        100 * summary["success_rate"],
        summary["n_episodes"],
        summary["mean_return"],
        Path(cfg["out"]) / "model.zip",
    )
    return 0
