"""The env's step motion check (fast checker, exact confirmation) against the exact checker on random motions.

A motion is a random free start configuration and a random action (the env's scaling, targets clipped to the
joint limits), sampled as the env samples it (``PlanningProblem.edge_joints``). The reference asks PyBullet
(:meth:`towerbench.world.World.in_collision_batch`) about every configuration: the fast verdict must stop at
the same configuration — no missed collision, and every reported collision is one PyBullet confirms.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from towerbench.envs.motion import MotionChecker

import towerbench  # noqa: F401  (registers the envs)
from towerbench import robot as rb
from towerbench.errors import ConfigError
from towerbench.problem import DEFAULT_MAX_SWEEP


def _compare(region: int, n_motions: int, seed: int) -> dict[str, int]:
    """Counts of the comparison over ``n_motions`` random motions in ``region``."""
    env = gym.make("TowerArm-v0", region=region)
    try:
        u = env.unwrapped
        env.reset(seed=seed)
        world, checker, problem = u.world, u._checker, u._problem
        assert checker.mode == "fast"
        rng = np.random.default_rng(seed)
        counts = {"motions": 0, "collisions": 0, "missed": 0, "unconfirmed": 0, "wrong_stop": 0, "exact_asked": 0}
        counts["configs"] = 0
        while counts["motions"] < n_motions:
            starts = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, (256, 6))
            free = ~world.in_collision_batch(starts)  # exact: random starts anywhere the arm is free
            for q0 in starts[free]:
                if counts["motions"] == n_motions:
                    break
                target = np.clip(q0 + rng.uniform(-1, 1, 6) * u._step_scale, rb.JOINT_LOWER, rb.JOINT_UPPER)
                qs = problem.edge_joints(q0, target, DEFAULT_MAX_SWEEP)
                verdict = checker.check(qs)
                exact = world.in_collision_batch(qs[1:])
                first = int(np.argmax(exact)) if exact.any() else None
                counts["motions"] += 1
                counts["configs"] += len(qs) - 1
                counts["exact_asked"] += verdict.n_exact
                counts["collisions"] += first is not None
                if first is not None and (not verdict.collision or verdict.stop > first):
                    counts["missed"] += 1
                if verdict.collision and not exact[verdict.stop]:  # the reported config qs[stop + 1]
                    counts["unconfirmed"] += 1
                if verdict.stop != (len(qs) - 1 if first is None else first):
                    counts["wrong_stop"] += 1
        return counts
    finally:
        env.close()


def _assert_agree(counts: dict[str, int]) -> None:
    assert counts["missed"] == 0, counts
    assert counts["unconfirmed"] == 0, counts
    assert counts["wrong_stop"] == 0, counts
    # the comparison must have tested collisions, and the screen must have spared PyBullet most configurations
    assert counts["collisions"] >= counts["motions"] // 50, counts
    assert counts["exact_asked"] < counts["configs"] // 4, counts


def test_fast_motion_check_agrees_with_exact_quick() -> None:
    _assert_agree(_compare(region=2, n_motions=600, seed=1))


@pytest.mark.slow
def test_fast_motion_check_agrees_with_exact_10000_motions() -> None:
    """≥ 10,000 random motions over the three regions: zero missed collisions, every report confirmed."""
    total: dict[str, int] = {}
    for region, n in ((1, 3334), (2, 3333), (3, 3333)):
        counts = _compare(region, n, seed=100 + region)
        _assert_agree(counts)
        for k, v in counts.items():
            total[k] = total.get(k, 0) + v
    assert total["motions"] >= 10_000


def test_exact_mode_is_the_reference() -> None:
    """``collision="exact"`` gives bit-identical seeded rollouts to the default fast mode, at more PyBullet calls."""
    runs = {}
    for mode in ("fast", "exact"):
        env = gym.make("TowerArm-v0", collision=mode)
        try:
            env.action_space.seed(3)
            obs, _ = env.reset(seed=3)
            seq, exact_calls = [obs], 0
            for _ in range(40):
                obs, r, term, trunc, info = env.step(env.action_space.sample())
                seq.append(np.append(obs, [r, term, info["collision"]]))
                exact_calls += info["n_exact_checks"]
                if term or trunc:
                    seq.append(env.reset()[0])
            runs[mode] = (seq, exact_calls)
        finally:
            env.close()
    assert len(runs["fast"][0]) == len(runs["exact"][0])
    for a, b in zip(runs["fast"][0], runs["exact"][0], strict=True):
        assert np.array_equal(a, b)
    assert runs["fast"][1] < runs["exact"][1] // 4


def test_unknown_collision_mode_rejected() -> None:
    with pytest.raises(ConfigError, match="unknown collision 'approx'"):
        gym.make("TowerArm-v0", collision="approx")
    from towerbench.world import World

    with World(2) as world, pytest.raises(ConfigError, match="unknown collision mode 'approx'"):
        MotionChecker(world, "approx")
