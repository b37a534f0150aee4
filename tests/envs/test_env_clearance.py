"""The environments' fast link clearances and motion screen against PyBullet, on random configurations.

:class:`towerbench.collision.distance.LinkClearances` is documented as a lower bound of PyBullet's
closest-point distance, at most ~1 mm low (cylinders padded to contain PyBullet's hull-with-margin ones):
here, on uniform random configurations of every region and one held-out tower variant, every link clear of
the tower has ``exact − 1 mm <= fast <= exact + 1 µm`` (PyBullet's own round-off measured ≤ 0.6 µm), and
every penetrating link is negative in both. :class:`towerbench.collision.screen.MotionScreen` never calls a
configuration free that PyBullet calls in collision.
"""

from __future__ import annotations

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.collision.distance import LinkClearances
from towerbench.collision.screen import MotionScreen
from towerbench.errors import ConfigError
from towerbench.world import World

#: Largest shortfall of the fast clearance below PyBullet's on a clear link (m); measured 0.73 mm.
MAX_LOW = 1.0e-3
#: Largest excess over PyBullet's (m): PyBullet's GJK round-off; measured 0.56 µm.
MAX_HIGH = 1.0e-6
CAP = 0.2


def _compare(world: World, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    qs = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, (n, 6))
    exact = np.array([world.link_clearances(q, CAP) for q in qs])
    fast = LinkClearances(world).batch(qs, CAP)
    return exact, fast


def _assert_bounds(exact: np.ndarray, fast: np.ndarray) -> None:
    clear = exact > 0
    assert clear.sum() > 0.8 * exact.size and (~clear).sum() > 50  # both cases were exercised
    err = fast[clear] - exact[clear]
    assert err.max() <= MAX_HIGH, err.max()
    assert err.min() >= -MAX_LOW, err.min()
    assert np.all(fast[~clear] < 0)  # a penetrating link is negative (not PyBullet's depth)
    # the fast value is not a constant shift: it follows PyBullet's over the whole range
    assert np.corrcoef(fast[clear], exact[clear])[0, 1] > 0.9999


@pytest.mark.parametrize("region", [1, 2, 3])
def test_fast_link_clearances_bound_pybullet(region: int) -> None:
    with World(region) as world:
        _assert_bounds(*_compare(world, 600, seed=region))


def test_fast_link_clearances_bound_pybullet_on_a_variant_tower() -> None:
    from towerbench.world import variant_world

    world = variant_world("bolts3", 2)
    try:
        _assert_bounds(*_compare(world, 400, seed=11))
    finally:
        world.close()


def test_single_batch_tool_tip_and_errors() -> None:
    with World(2) as world:
        clear = LinkClearances(world)
        qs = np.random.default_rng(0).uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, (20, 6))
        batch = clear.batch(qs, CAP)
        for q, row in zip(qs, batch, strict=True):
            np.testing.assert_array_equal(clear(q, CAP), row)
            np.testing.assert_allclose(clear.tool_tip(q), world.ee_position(q), atol=1e-12)
        assert np.all(batch <= CAP)
        with pytest.raises(ConfigError, match="6 joints"):
            clear(np.zeros(5))
        with pytest.raises(ConfigError, match="tolerance"):
            LinkClearances(world, tolerance=0.0)


def test_motion_screen_never_clears_an_exact_collision() -> None:
    with World(2) as world:
        screen = MotionScreen(world.fast_checker(), LinkClearances(world))
        rng = np.random.default_rng(5)
        qs = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, (1500, 6))
        exact = world.in_collision_batch(qs)
        flagged = np.zeros(len(qs), bool)
        start = 0
        while (i := screen.first_flag(qs, start)) >= 0:
            flagged[i] = True
            start = i + 1
        assert not np.any(exact & ~flagged)  # every exact collision is flagged
        sphere = world.fast_checker().in_collision_batch(qs)
        assert np.all(sphere | ~flagged)  # the screen flags a subset of the sphere checker's flags
        assert (sphere & ~exact).sum() > (flagged & ~exact).sum()  # and removes false flags
        assert screen.n_checks == len(qs)


@pytest.mark.bench
def test_print_clearance_errors_and_exact_calls(capsys: pytest.CaptureFixture[str]) -> None:
    """``pytest -m bench tests/envs/test_env_clearance.py -s``: measured error bounds and PyBullet calls per step."""
    import gymnasium as gym

    import towerbench  # noqa: F401  (registers the envs)

    lines = []
    for region in (1, 2, 3):
        with World(region) as world:
            exact, fast = _compare(world, 1500, seed=100 + region)
        clear = exact > 0
        err = fast[clear] - exact[clear]
        lines.append(
            f"region {region}: {clear.sum()} clear link distances, fast - PyBullet in "
            f"[{err.min() * 1e3:.3f} mm, {err.max() * 1e6:.3f} µm]; {(~clear).sum()} penetrating, all negative: "
            f"{bool(np.all(fast[~clear] < 0))}"
        )
    env = gym.make("TowerArm-v0", region=2)
    try:
        env.action_space.seed(0)
        env.reset(seed=0)
        steps, asked, collisions, screened = 2000, 0, 0, 0
        for _ in range(steps):
            _, _, term, trunc, info = env.step(env.action_space.sample())
            asked += info["n_exact_checks"]
            collisions += info["collision"]
            screened += info["n_checks"]
            if term or trunc:
                env.reset()
    finally:
        env.close()
    lines.append(
        f"TowerArm-v0 region 2, {steps} random-action steps: {screened} configurations screened, "
        f"{asked} asked of PyBullet, {collisions} collisions"
    )
    with capsys.disabled():
        print("\n" + "\n".join(lines))
    assert asked >= collisions
