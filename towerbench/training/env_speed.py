"""Throughput of the Gymnasium envs as an RL user measures it: random-action steps per second, one process.

``towerbench env-speed`` (or ``pytest -m bench tests/envs/test_env_speed.py -s``) times ``TowerArm-v0`` and, when
``panda-gym`` is installed, ``PandaReach-v3`` (PyBullet too) side by side: repeats alternate between the envs
so that both see the same machine load, and the medians and their ratio are printed. ``vector=[1,2]`` also
times ``gym.make_vec(..., vectorization_mode="async")`` with 1, 2, … workers; ``profile=N`` profiles N
TowerArm-v0 steps instead (cProfile). The keys and their defaults: :data:`ENV_SPEED_ARGS`.
Episode resets are part of the timed loop (as in training); env construction and a warm-up are not.
"""

from __future__ import annotations

import importlib.util
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any, TextIO


def steps_per_s(env: Any, steps: int, seed: int = 0, warmup: int = 100) -> float:
    """Random-action steps per second of a made env (resetting at episode end)."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    for _ in range(warmup):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_steps_per_s(env_id: str, num_envs: int, steps: int, seed: int = 0, **kwargs: Any) -> float:
    """Env steps per second (all workers together) of ``gym.make_vec(env_id, num_envs, "async")``."""
    import gymnasium as gym

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="async", **kwargs)
    try:
        venv.action_space.seed(seed)
        venv.reset(seed=seed)
        for _ in range(20):
            venv.step(venv.action_space.sample())  # autoreset: no manual reset needed
        n = max(1, steps // num_envs)
        t0 = time.perf_counter()
        for _ in range(n):
            venv.step(venv.action_space.sample())
        return n * num_envs / (time.perf_counter() - t0)
    finally:
        venv.close()


def side_by_side(steps: int = 2000, repeats: int = 5, region: int = 2, exact: bool = False) -> dict[str, Any]:
    """Median steps/s of TowerArm-v0 and (if installed) PandaReach-v3 over alternating repeats, and the ratio.

    Args:
        steps: Timed steps per repeat and env.
        repeats: Alternating repeats (the median is reported).
        region: TowerArm's region.
        exact: Also time TowerArm-v0 with ``collision="exact"`` (PyBullet for every configuration: what the
            fast screen saves), on a tenth of the steps.
    """
    import gymnasium as gym

    import towerbench  # noqa: F401  (registers the envs)

    envs = {"TowerArm-v0": gym.make("TowerArm-v0", region=region)}
    if exact:
        envs["TowerArm-v0 exact"] = gym.make("TowerArm-v0", region=region, collision="exact")
    if importlib.util.find_spec("panda_gym") is not None:
        import panda_gym  # noqa: F401  (registers PandaReach-v3)

        envs["PandaReach-v3"] = gym.make("PandaReach-v3")
    rates: dict[str, list[float]] = {k: [] for k in envs}
    try:
        for r in range(repeats):
            for name, env in envs.items():
                n = max(1, steps // 10) if name.endswith("exact") else steps
                rates[name].append(steps_per_s(env, n, seed=r))
    finally:
        for env in envs.values():
            env.close()
    out: dict[str, Any] = {"steps": steps, "repeats": repeats, "region": region, "rates": rates}
    out["median"] = {k: statistics.median(v) for k, v in rates.items()}
    if "PandaReach-v3" in out["median"]:
        out["ratio"] = out["median"]["TowerArm-v0"] / out["median"]["PandaReach-v3"]
    return out


def profile_steps(steps: int, region: int = 2, top: int = 15) -> str:
    """cProfile of ``steps`` random-action steps of TowerArm-v0 (after a warm-up): top functions, cumulative time."""
    import cProfile
    import io
    import pstats

    import gymnasium as gym

    import towerbench  # noqa: F401  (registers the envs)

    env = gym.make("TowerArm-v0", region=region)
    try:
        steps_per_s(env, 10, seed=0)  # warm-up
        prof = cProfile.Profile()
        prof.enable()
        steps_per_s(env, steps, seed=1, warmup=0)
        prof.disable()
    finally:
        env.close()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def format_result(res: dict[str, Any]) -> str:
    """Human-readable lines of :func:`side_by_side`'s result."""
    lines = [f"random actions, {res['steps']} steps x {res['repeats']} alternating repeats, one process:"]
    for name, rates in res["rates"].items():
        lines.append(
            f"  {name:18s} median {res['median'][name]:7.0f} steps/s  (repeats: {', '.join(f'{r:.0f}' for r in rates)})"
        )
    if "ratio" in res:
        lines.append(f"  ratio TowerArm-v0 / PandaReach-v3: {res['ratio']:.2f}x")
    else:
        lines.append("  PandaReach-v3 not measured: panda-gym is not installed (pip install panda-gym==3.0.7)")
    return "\n".join(lines)


#: The keys of ``towerbench env-speed`` and their defaults.
ENV_SPEED_ARGS: dict[str, Any] = {
    "steps": 2000,
    "repeats": 5,
    "region": 2,
    "vector": [],
    "exact": False,
    "profile": 0,
}


def env_speed_main(argv: Sequence[str], out: TextIO | None = None) -> int:
    """``towerbench env-speed [key=value ...]``: print the side-by-side throughput (and the async vector
    scaling with ``vector=[1,2]``, or a profile with ``profile=N``); returns the exit status.

    Args:
        argv: ``key=value`` arguments (:data:`ENV_SPEED_ARGS`).
        out: Where the figures go (default stdout).

    Raises:
        ConfigError: A bad key or value (the CLI prints it and exits 2).
    """
    from towerbench.args import parse_overrides
    from towerbench.errors import ConfigError

    o = parse_overrides(argv, ENV_SPEED_ARGS, command="env-speed")
    for key in ("steps", "repeats"):
        if o[key] < 1:
            raise ConfigError(f"{key}={o[key]}: {key} must be >= 1")
    if o["profile"] < 0:
        raise ConfigError(f"profile={o['profile']}: profile must be >= 0 steps (0: no profile)")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in o["vector"]):
        raise ConfigError(f"vector={o['vector']}: vector must be a list of worker counts >= 1, e.g. [1,2]")
    stream = sys.stdout if out is None else out
    if o["profile"]:
        stream.write(profile_steps(o["profile"], o["region"]))
        return 0
    stream.write(format_result(side_by_side(o["steps"], o["repeats"], o["region"], o["exact"])) + "\n")
    for n in o["vector"]:
        rate = vector_steps_per_s("TowerArm-v0", n, o["steps"], region=o["region"])
        stream.write(f"  TowerArm-v0 make_vec async, {n} workers: {rate:7.0f} env steps/s\n")
    return 0
