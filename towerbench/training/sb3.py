"""``towerbench train``: train a stable-baselines3 agent on a towerbench env, evaluate it on held-out queries.

The configuration is ``conf/train.yaml`` composed with Hydra's public compose API (``key=value`` overrides,
``+algo_kwargs.NAME=VALUE`` for any other constructor argument of the algorithm) and validated before
anything is built. torch and stable-baselines3 (the ``rl`` extra) are imported only when training starts, so
``--help`` and config errors work without them.

A run is what an SB3 user expects: ``n_envs`` training envs (``SubprocVecEnv`` or ``DummyVecEnv``), each
wrapped in ``Monitor``; SB3's logger writing ``progress.csv`` (and TensorBoard event files when
``tensorboard`` is installed); an ``EvalCallback`` that runs the deterministic policy once per held-out query
every ``eval_freq`` steps (``evaluations.npz``: timesteps, returns, lengths, successes; ``best_model.zip``) and
a ``CheckpointCallback`` (``checkpoints/model_<steps>_steps.zip``). Outputs in ``out``: those, ``monitor/``
(per-env episode CSVs), ``model.zip``, ``eval.json`` (the final held-out evaluation) and ``config.yaml``.
"""

from __future__ import annotations

import json
import logging
import math
import re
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
#: Keys that only one kind of algorithm takes (dropped for the other kind).
ON_POLICY_ONLY = ("n_steps",)
OFF_POLICY_ONLY = ("learning_starts", "buffer_size")
HELP_FLAGS = ("-h", "--help")
VEC_ENVS = ("auto", "subproc", "dummy")

USAGE = """usage: towerbench train [key=value ...] [+algo_kwargs.NAME=VALUE ...]

Train a stable-baselines3 agent (sac, td3 or ppo; the [rl] extra) on TowerArm-v0 or TowerArmGoal-v0 and
evaluate it on the held-out queries. Keys and defaults (conf/train.yaml):
"""


def usage() -> str:
    """The ``--help`` text: the usage line and the commented defaults of ``conf/train.yaml``."""
    return USAGE + "\n" + (conf_dir() / "train.yaml").read_text()


def _one_line(err: BaseException) -> str:
    """A Hydra/OmegaConf error (message and cause) folded into one line."""
    parts = [" ".join(line.strip() for line in str(err).splitlines() if line.strip()) or type(err).__name__]
    cause = err.__cause__
    if cause is not None and str(cause).strip() and str(cause).splitlines()[0] not in parts[0]:
        parts.append(" ".join(line.strip() for line in str(cause).splitlines() if line.strip()))
    return ": ".join(parts)


def _config_error(err: BaseException) -> ConfigError:
    """A one-line :class:`ConfigError` for a Hydra/OmegaConf composition error."""
    unknown = re.match(r"Could not override '([^']+)'", str(err))
    if unknown and "not in struct" in _one_line(err):
        from omegaconf import OmegaConf

        if unknown[1].startswith("algo_kwargs."):
            return ConfigError(f"algo_kwargs has no {unknown[1]!r} to override: add it with +{unknown[1]}=VALUE")

        known = ", ".join(str(k) for k in OmegaConf.load(conf_dir() / "train.yaml"))
        return ConfigError(
            f"unknown key {unknown[1]!r}; known keys: {known} (algorithm arguments: +algo_kwargs.NAME=VALUE)"
        )
    return ConfigError(f"invalid train config: {_one_line(err)}")


def compose_config(overrides: Sequence[str]) -> dict[str, Any]:
    """``conf/train.yaml`` with ``overrides`` applied, resolved to plain containers and validated.

    Args:
        overrides: Hydra override strings (``key=value``, ``+algo_kwargs.NAME=VALUE``).

    Returns:
        The resolved configuration (``region`` as its integer id).

    Raises:
        ConfigError: Malformed or unknown overrides, or invalid values (one line naming the input).
    """
    from hydra import compose, initialize_config_module
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    flags = [a for a in overrides if a.startswith("-")]
    if flags:
        raise ConfigError(f"unknown option(s) {flags}; towerbench train takes key=value overrides (see --help)")
    try:
        with initialize_config_module("towerbench.conf", version_base="1.3", job_name="towerbench_train"):
            cfg = compose("train", overrides=list(overrides))
        out = OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException, ValueError) as err:
        raise _config_error(err) from err
    assert isinstance(out, dict)
    validate_config(out)
    return out


def _region_id(value: Any) -> int:
    """The id of region ``value`` (an id, ``"region<N>"`` or a name), without building the tower."""
    from towerbench.tower import REGION_SPECS

    key = str(value).strip().lower().removeprefix("region")
    for spec in REGION_SPECS:
        if not isinstance(value, bool) and key in (str(spec.id), spec.name):
            return spec.id
    valid = ", ".join(f"{s.id} ({s.name})" for s in REGION_SPECS)
    raise ConfigError(f"unknown region {value!r}; valid regions: {valid}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _require(ok: bool, key: str, what: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key} must be {what}, got {value!r}")


def _check_queries(key: str, value: Any) -> None:
    from towerbench.queries.model import EPISODE_POOLS

    if isinstance(value, str) and (value in EPISODE_POOLS or Path(value).is_file()):
        return
    raise ConfigError(f"{key} must be one of {', '.join(EPISODE_POOLS)} or an existing query file, got {value!r}")


def validate_config(cfg: dict[str, Any]) -> None:
    """Check every value the run uses (Hydra does not) and normalize ``cfg["region"]`` to its id.

    Raises:
        ConfigError: The first invalid value, named with what it must be.
    """
    from towerbench.envs.registration import towerbench_env_ids
    from towerbench.envs.rewards import REWARD_TYPES
    from towerbench.envs.tower_arm import CONTROL_MODES

    if cfg["algo"] not in ALGOS:
        raise ConfigError(f"unknown algo {cfg['algo']!r}; choose one of {', '.join(ALGOS)}")
    env_ids = towerbench_env_ids()
    if cfg["env"] not in env_ids:
        raise ConfigError(f"unknown env {cfg['env']!r}; choose one of {', '.join(env_ids)}")
    cfg["region"] = _region_id(cfg["region"])
    if cfg["control_mode"] not in CONTROL_MODES:
        raise ConfigError(f"unknown control_mode {cfg['control_mode']!r}; choose one of {', '.join(CONTROL_MODES)}")
    if cfg["reward_type"] is not None and cfg["reward_type"] not in REWARD_TYPES:
        raise ConfigError(f"unknown reward_type {cfg['reward_type']!r}; choose one of {', '.join(REWARD_TYPES)}")
    for key in ("total_timesteps", "max_episode_steps", "eval_repeats", "n_sampled_goal", "n_envs"):
        _require(_is_int(cfg[key]) and cfg[key] >= 1, key, "a positive integer", cfg[key])
    for key in ("eval_freq", "checkpoint_freq"):
        _require(_is_int(cfg[key]) and cfg[key] >= 0, key, "a non-negative integer (0: off)", cfg[key])
    if cfg["vec_env"] not in VEC_ENVS:
        raise ConfigError(f"unknown vec_env {cfg['vec_env']!r}; choose one of {', '.join(VEC_ENVS)}")
    if cfg["collision"] not in ("fast", "exact"):
        raise ConfigError(f"unknown collision {cfg['collision']!r}; choose one of fast, exact")
    _require(_is_int(cfg["seed"]) and cfg["seed"] >= 0, "seed", "a non-negative integer", cfg["seed"])
    _require(_is_number(cfg["margin"]) and cfg["margin"] >= 0, "margin", "a finite number >= 0 (m)", cfg["margin"])
    for key in ("her", "progress"):
        _require(isinstance(cfg[key], bool), key, "true or false", cfg[key])
    _check_queries("train_queries", cfg["train_queries"])
    _check_queries("eval_queries", cfg["eval_queries"])
    checks = {
        "learning_rate": (lambda v: _is_number(v) and v > 0, "a positive number"),
        "gamma": (lambda v: _is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
        "batch_size": (lambda v: _is_int(v) and v >= 1, "a positive integer"),
        "buffer_size": (lambda v: _is_int(v) and v >= 1, "a positive integer"),
        "n_steps": (lambda v: _is_int(v) and v >= 2, "an integer >= 2"),
        "learning_starts": (lambda v: _is_int(v) and v >= 0, "a non-negative integer"),
        "net_arch": (
            lambda v: isinstance(v, list) and bool(v) and all(_is_int(n) and n >= 1 for n in v),
            "a non-empty list of positive layer widths, e.g. [256,256]",
        ),
    }
    for key, (ok, what) in checks.items():
        if cfg.get(key) is not None:
            _require(ok(cfg[key]), key, what, cfg[key])
    if not isinstance(cfg["algo_kwargs"], dict):
        raise ConfigError(f"algo_kwargs must be a mapping (+algo_kwargs.NAME=VALUE), got {cfg['algo_kwargs']!r}")
    if not cfg.get("out") or not isinstance(cfg["out"], str):
        raise ConfigError(f"out (the output directory) must be set, got {cfg.get('out')!r}")


def _env_kwargs(cfg: dict[str, Any], queries: str) -> dict[str, Any]:
    kw: dict[str, Any] = {
        "region": cfg["region"],
        "control_mode": cfg["control_mode"],
        "margin": float(cfg["margin"]),
        "collision": cfg["collision"],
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


def model_kwargs(cfg: dict[str, Any], goal_env: bool) -> dict[str, Any]:
    """Constructor arguments of the algorithm: towerbench's defaults, the config's keys, then ``algo_kwargs``.

    ``algo_kwargs`` wins over everything (so ``+algo_kwargs.verbose=1`` or ``+algo_kwargs.device=cuda``
    replace the defaults ``verbose=0``, ``device="cpu"``).

    Args:
        cfg: A validated config.
        goal_env: Whether the env has a Dict observation (HER applies with sac/td3).
    """
    algo = cfg["algo"]
    kwargs: dict[str, Any] = {"seed": int(cfg["seed"]), "device": "cpu", "verbose": 0}
    skip = ON_POLICY_ONLY if algo in OFF_POLICY else OFF_POLICY_ONLY
    kwargs.update({k: cfg[k] for k in ALGO_KEYS if cfg.get(k) is not None and k not in skip})
    if cfg.get("net_arch") is not None:
        kwargs["policy_kwargs"] = {"net_arch": list(cfg["net_arch"])}
    if goal_env and algo in OFF_POLICY and cfg["her"]:
        from stable_baselines3 import HerReplayBuffer

        kwargs["replay_buffer_class"] = HerReplayBuffer
        kwargs["replay_buffer_kwargs"] = {
            "n_sampled_goal": int(cfg["n_sampled_goal"]),
            "goal_selection_strategy": "future",
        }
        # HER samples only finished episodes: wait for two before learning
        kwargs.setdefault("learning_starts", 2 * int(cfg["max_episode_steps"]))
    kwargs.update(cfg["algo_kwargs"])
    return kwargs


def build_model(cfg: dict[str, Any], env: Any) -> Any:
    """The SB3 model for ``cfg`` on the vectorized ``env`` (CPU; HER for a goal env with sac/td3).

    Raises:
        ConfigError: Settings the algorithm's constructor rejects (e.g. an unknown ``algo_kwargs`` name).
    """
    from gymnasium import spaces
    from stable_baselines3 import PPO, SAC, TD3

    cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[cfg["algo"]]
    goal_env = isinstance(env.observation_space, spaces.Dict)
    kwargs = model_kwargs(cfg, goal_env)
    policy = "MultiInputPolicy" if goal_env else "MlpPolicy"
    try:
        return cls(policy, env, **kwargs)
    except (TypeError, ValueError, AssertionError) as err:
        # SB3 checks some settings with assert (e.g. PPO's n_steps * n_envs > 1)
        raise ConfigError(f"bad settings for {cfg['algo']}: {_one_line(err)}") from err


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


def _query_cycle(env: Any) -> Any:
    """``env`` wrapped so that its resets without ``options["query"]`` walk its query pool in order.

    SB3's ``evaluate_policy`` resets without options (the VecEnv auto-resets at episode end), so an eval env
    drawing queries at random would evaluate some held-out queries twice and others never; wrapped,
    ``len(queries)`` consecutive episodes cover every query once, whatever the starting offset.
    """
    import gymnasium as gym

    class QueryCycle(gym.Wrapper):  # type: ignore[type-arg]
        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self._next = 0

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            options = dict(options or {})
            if options.get("query") is None:
                options["query"] = self._next
                self._next = (self._next + 1) % len(self.env.unwrapped.queries)
            return self.env.reset(seed=seed, options=options)

    return QueryCycle(env)


def _make_env_fn(cfg: dict[str, Any], queries: str, cycle: bool = False) -> Any:
    """A picklable-by-cloudpickle factory of one env for ``cfg`` (``SubprocVecEnv`` builds it in a worker)."""
    env_kwargs = _env_kwargs(cfg, queries)

    def make() -> Any:
        import gymnasium as gym

        import towerbench  # noqa: F401  (registers the envs in a fresh worker process)

        env = gym.make(cfg["env"], **env_kwargs)
        return _query_cycle(env) if cycle else env

    return make


def _vec_env_class(cfg: dict[str, Any]) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    kind = cfg["vec_env"]
    if kind == "auto":
        kind = "subproc" if int(cfg["n_envs"]) > 1 else "dummy"
    return SubprocVecEnv if kind == "subproc" else DummyVecEnv


def _logger(out: Path, verbose: int) -> tuple[Any, list[str]]:
    """SB3's logger into ``out``: CSV always, TensorBoard when installed, stdout with ``verbose >= 1``."""
    import importlib.util

    from stable_baselines3.common.logger import configure

    formats = ["csv"]
    if importlib.util.find_spec("tensorboard") is not None:
        formats.append("tensorboard")
    if verbose >= 1:
        formats.append("stdout")
    return configure(str(out), formats), formats


def _callbacks(cfg: dict[str, Any], out: Path, eval_env: Any, n_eval: int) -> list[Any]:
    """Progress bar, ``EvalCallback`` on the held-out queries and ``CheckpointCallback`` (frequencies in env steps)."""
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    n_envs = int(cfg["n_envs"])
    callbacks: list[Any] = []
    if cfg["progress"]:
        callbacks.append(_progress_callback(int(cfg["total_timesteps"])))
    if eval_env is not None:
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=n_eval,
                eval_freq=max(int(cfg["eval_freq"]) // n_envs, 1),
                log_path=str(out),
                best_model_save_path=str(out),
                deterministic=True,
                verbose=0,
            )
        )
    if int(cfg["checkpoint_freq"]) > 0:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(int(cfg["checkpoint_freq"]) // n_envs, 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
            )
        )
    return callbacks


def train(cfg: dict[str, Any]) -> dict[str, Any]:
    """Train with SB3's logger, Monitor, EvalCallback and checkpoints in ``cfg["out"]``; return the final summary.

    Raises:
        ConfigError: The ``rl`` extra is missing, the output directory cannot be made, or the algorithm rejects
            the settings.
    """
    try:
        import torch
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.utils import set_random_seed
    except ImportError as err:
        raise ConfigError(f"training needs the 'rl' extra (pip install 'towerbench[rl]'): {err}") from err
    from omegaconf import OmegaConf

    import towerbench  # noqa: F401  (registers the envs)
    from towerbench.envs.tower_arm import resolve_queries

    torch.set_num_threads(1)
    set_random_seed(int(cfg["seed"]))
    out = Path(cfg["out"])
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create the output directory out={cfg['out']!r}: {err.strerror}") from err
    OmegaConf.save(OmegaConf.create(cfg), out / "config.yaml")

    n_envs = int(cfg["n_envs"])
    venv = make_vec_env(
        _make_env_fn(cfg, cfg["train_queries"]),
        n_envs=n_envs,
        seed=int(cfg["seed"]),
        monitor_dir=str(out / "monitor"),
        vec_env_cls=_vec_env_class(cfg),
        monitor_kwargs={"info_keywords": ("is_success",)},
    )
    eval_env = None
    try:
        if int(cfg["eval_freq"]) > 0:
            eval_env = make_vec_env(
                _make_env_fn(cfg, cfg["eval_queries"], cycle=True),
                n_envs=1,
                seed=int(cfg["seed"]) + 10_007,
                vec_env_cls=_vec_env_class(cfg),  # the train env's class: EvalCallback warns otherwise
            )
        n_eval = len(resolve_queries(cfg["region"], cfg["eval_queries"])) * int(cfg["eval_repeats"])
        model = build_model(cfg, venv)
        logger, formats = _logger(out, int(getattr(model, "verbose", 0)))
        model.set_logger(logger)
        callbacks = _callbacks(cfg, out, eval_env, n_eval)
        t0 = time.perf_counter()
        model.learn(total_timesteps=int(cfg["total_timesteps"]), callback=callbacks or None)
        train_s = time.perf_counter() - t0
        model.save(out / "model.zip")
    finally:
        venv.close()
        if eval_env is not None:
            eval_env.close()
    t1 = time.perf_counter()
    result = evaluate(model, cfg)
    summary = {
        "env": cfg["env"],
        "algo": cfg["algo"],
        "region": cfg["region"],
        "seed": int(cfg["seed"]),
        "control_mode": cfg["control_mode"],
        "reward_type": cfg.get("reward_type"),
        "her": bool(cfg["her"] and cfg["algo"] in OFF_POLICY and cfg["env"] == "TowerArmGoal-v0"),
        "n_envs": n_envs,
        "total_timesteps": int(cfg["total_timesteps"]),
        "timesteps_done": int(model.num_timesteps),
        "train_time_s": train_s,
        "train_steps_per_s": int(model.num_timesteps) / max(train_s, 1e-9),
        "eval_time_s": time.perf_counter() - t1,
        "eval_queries": cfg["eval_queries"],
        "log_formats": formats,
        "torch_version": torch.__version__,
        **result,
    }
    (out / "eval.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def train_main(argv: Sequence[str]) -> int:
    """Entry of ``towerbench train key=value ...``; returns the exit status (0 on success or ``--help``).

    Raises:
        ConfigError: Bad overrides or missing ``rl`` extra (the CLI prints it and exits 2).
    """
    if any(a in HELP_FLAGS for a in argv):
        print(usage())
        return 0
    cfg = compose_config(argv)
    summary = train(cfg)
    log.info(
        "%s on %s region %s: success %.0f %% over %d held-out episodes, mean return %.2f; wrote %s",
        cfg["algo"],
        cfg["env"],
        cfg["region"],
        100 * summary["success_rate"],
        summary["n_episodes"],
        summary["mean_return"],
        Path(cfg["out"]) / "model.zip",
    )
    return 0
