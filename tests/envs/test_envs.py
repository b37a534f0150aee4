"""The Gymnasium environments: API checkers, determinism, vectorization, leaks, NaN actions, rendering."""

from __future__ import annotations

import gc
import logging
import resource
import warnings

import gymnasium as gym
import numpy as np
import pytest
from towerbench.envs.registration import register_envs, towerbench_env_ids
from towerbench.envs.tower_arm import TowerArmEnv

import towerbench  # noqa: F401  (registers the envs)
from towerbench import robot as rb
from towerbench.problem import PlanningProblem
from towerbench.queries.model import Query, load_queries

ENV_IDS = towerbench_env_ids()


@pytest.fixture(scope="module")
def queries() -> list[Query] | None:
    """The env's default query set: the frozen region-2 queries (loaded here so a broken asset fails early)."""
    assert len(load_queries(2)) >= 20
    return None


def _make(env_id: str, queries: list[Query] | None, **kw: object) -> gym.Env:
    return gym.make(env_id, **({} if queries is None else {"queries": queries}), **kw)


def test_registered_lazily_and_idempotent() -> None:
    assert {"TowerArm-v0", "TowerArmGoal-v0"} <= set(ENV_IDS)
    assert register_envs() == []  # already registered on import
    spec = gym.spec("TowerArm-v0")
    assert spec.entry_point == "towerbench.envs.tower_arm:TowerArmEnv"
    assert spec.max_episode_steps == 200


def test_import_registers_without_loading_env_modules() -> None:
    """``import towerbench`` registers string entry points only: no env module (hence no PyBullet) is loaded."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium, towerbench\n"
        "ids = [i for i, s in gymnasium.registry.items() if str(s.entry_point).startswith('towerbench.')]\n"
        "assert {'TowerArm-v0', 'TowerArmGoal-v0'} <= set(ids), ids\n"
        "assert all(isinstance(gymnasium.spec(i).entry_point, str) for i in ids)\n"
        "heavy = ('pybullet', 'towerbench.envs.tower_arm', 'towerbench.envs.goal_env')\n"
        "loaded = [m for m in heavy if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_checkers_pass_without_warnings(env_id: str, queries: list[Query] | None) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = _make(env_id, queries)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
            sb3_check_env(env.unwrapped, warn=True)
        assert [str(w.message) for w in caught] == []
    finally:
        env.close()


def test_spaces_and_observation_layout(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries)
    try:
        assert env.action_space == gym.spaces.Box(-1, 1, (6,), np.float32)
        assert env.observation_space.shape == (23,) and env.observation_space.dtype == np.float32
        obs, info = env.reset(seed=3, options={"query": 0})
        u = env.unwrapped
        q = u.joints
        np.testing.assert_allclose(obs[0:6], q, atol=1e-6)
        np.testing.assert_allclose(obs[6:9], u.world.ee_position(q), atol=1e-5)
        np.testing.assert_allclose(obs[9:12], u.queries[0].goal_position, atol=1e-5)
        np.testing.assert_allclose(obs[12:15], obs[9:12] - obs[6:9], atol=1e-5)
        # the default "fast" clearances: a lower bound of PyBullet's closest points, at most ~1 mm low
        exact = np.minimum(u.world.link_clearances(q, 0.2), 0.2)
        assert np.all(obs[15:22] <= exact + 1e-5) and np.all(obs[15:22] >= exact - 1.5e-3), (obs[15:22], exact)
        np.testing.assert_allclose(obs[15:22], np.clip(u._measurer.fast(q, 0.2), -0.2, 0.2), atol=1e-6)
        assert obs[22] == pytest.approx(rb.manipulability(q) / rb.C_MAX, rel=1e-5)
        assert info["distance"] == pytest.approx(float(np.linalg.norm(obs[12:15])), abs=1e-5)
        assert info["clearance"] == pytest.approx(float(obs[15:22].min()), abs=1e-6)
    finally:
        env.close()


def test_exact_clearance_mode_observes_pybullet_closest_points(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries, clearance="exact")
    try:
        env.action_space.seed(1)
        obs, _ = env.reset(seed=1)
        for _ in range(5):
            q = env.unwrapped.joints
            np.testing.assert_allclose(
                obs[15:22], np.minimum(env.unwrapped.world.link_clearances(q, 0.2), 0.2), atol=1e-6
            )
            obs, *_ = env.step(env.action_space.sample())
    finally:
        env.close()
    with pytest.raises(towerbench.errors.ConfigError, match="unknown clearance 'sphere'"):
        gym.make("TowerArm-v0", clearance="sphere")


def _flat(obs: object) -> np.ndarray:
    """An observation as one vector (a Dict observation's entries in key order)."""
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(obs[k]).ravel() for k in sorted(obs)])
    return np.asarray(obs)


def _rollout(env_id: str, seed: int, queries: list[Query] | None, n: int = 50) -> tuple[np.ndarray, ...]:
    """Observations, rewards, terminations and query ids of ``n`` seeded random steps (resetting at episode end)."""
    env = _make(env_id, queries)
    try:
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        all_obs, rewards, terms, query_ids = [_flat(obs)], [], [], [info["query_id"]]
        for _ in range(n):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            all_obs.append(_flat(obs))
            rewards.append(r)
            terms.append(term)
            if term or trunc:
                obs, info = env.reset()
                all_obs.append(_flat(obs))
                query_ids.append(info["query_id"])
        return np.array(all_obs), np.array(rewards), np.array(terms), np.array(query_ids)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout_different_seed_differs(env_id: str, queries: list[Query] | None) -> None:
    a, b, c = _rollout(env_id, 7, queries), _rollout(env_id, 7, queries), _rollout(env_id, 8, queries)
    for x, y in zip(a, b, strict=True):
        assert x.shape == y.shape and np.array_equal(x, y)  # exact: same seed, bit-identical episodes
    assert np.isfinite(a[0]).all() and np.isfinite(a[1]).all()
    assert not (a[0].shape == c[0].shape and np.array_equal(a[0], c[0]))


def test_reset_chooses_query_and_is_repeatable(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries)
    try:
        u = env.unwrapped
        o1, _ = env.reset(seed=11)
        o2, _ = env.reset(seed=11)
        assert np.array_equal(o1, o2)
        last = len(u.queries) - 1
        obs, info = env.reset(options={"query": last})
        assert info["query"] == last
        np.testing.assert_allclose(obs[0:6], u.queries[last].start_joints, atol=1e-6)
        with pytest.raises(towerbench.errors.QueryError):
            env.reset(options={"query": last + 1})
    finally:
        env.close()


def test_nan_action_rejected_state_unchanged(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries)
    try:
        obs, _ = env.reset(seed=0)
        q = env.unwrapped.joints
        for bad in ([np.nan] * 6, [0, 0, np.inf, 0, 0, 0]):
            with pytest.raises(ValueError):
                env.step(np.array(bad, np.float32))
            assert np.array_equal(env.unwrapped.joints, q)
        with pytest.raises(ValueError):
            env.step(np.zeros(5, np.float32))
        obs2, *_ = env.step(np.zeros(6, np.float32))  # still usable; zero action does not move the arm
        assert np.array_equal(obs2[:6], obs[:6])
    finally:
        env.close()


@pytest.mark.parametrize("mode", ["joint_velocity", "joint_delta"])
def test_action_scaling_and_joint_limits(mode: str, queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries, control_mode=mode)
    try:
        env.reset(seed=0, options={"query": 0})
        u = env.unwrapped
        q0 = u.joints
        a = np.array([0.5, 0, 0, 0, 0, -1.0], np.float32)
        _, _, _, _, info = env.step(a)
        scale = rb.VELOCITY_LIMITS * 0.05 if mode == "joint_velocity" else np.full(6, 0.05)
        if not info["collision"]:
            np.testing.assert_allclose(u.joints - q0, a * scale, atol=1e-6)
        # a target beyond the limits is clipped: set q6 at its upper limit and push further
        u._q = np.array(u._q)
        u._q[5] = rb.JOINT_UPPER[5]
        u._state = u._measure(u._q)
        env.step(np.array([0, 0, 0, 0, 0, 1.0], np.float32))
        assert u.joints[5] == pytest.approx(rb.JOINT_UPPER[5])
    finally:
        env.close()


def test_collision_detected_and_arm_stops(queries: list[Query] | None) -> None:
    """Drive one joint until a collision: the arm stops at a free configuration."""
    env = _make("TowerArm-v0", queries, max_episode_steps=400)
    try:
        env.reset(seed=0, options={"query": 0})
        u = env.unwrapped
        info: dict = {}
        trials = [(k, j, sign) for k in range(min(3, len(u.queries))) for j in (1, 2) for sign in (1.0, -1.0)]
        for k, j, sign in trials:
            env.reset(seed=0, options={"query": k})
            action = np.zeros(6, np.float32)
            action[j] = sign
            for _ in range(60):
                _, r, term, trunc, info = env.step(action)
                if term or trunc:
                    break
            if info.get("collision"):
                break
        assert info["collision"], "no joint motion reached the tower or the platform"
        assert term and r < -4.0  # dense: collision penalty 5
        assert not u.world.in_collision(u.joints)
    finally:
        env.close()


def test_motion_check_matches_dense_edge_checks(queries: list[Query] | None) -> None:
    """The fast-then-confirm motion check agrees with a full exact 2.5 mm edge check (long motions, smoke test;
    ``tests/envs/test_env_checker.py`` compares 10,000 step motions)."""
    env = _make("TowerArm-v0", queries)
    rng = np.random.default_rng(5)
    try:
        u = env.unwrapped
        mismatches = 0
        hits = 0
        for trial in range(40):
            env.reset(seed=trial)
            q0 = u.joints
            target = np.clip(q0 + rng.uniform(-1, 1, 6) * u._step_scale * 12, rb.JOINT_LOWER, rb.JOINT_UPPER)
            state = u._move(q0, target)
            prob = PlanningProblem(u.world, u.queries[u._query_index], "joint")
            full_free = all(not u.world.in_collision(q) for q in prob.edge_joints(q0, target)[1:])
            hits += not full_free
            mismatches += bool(state["collision"]) == full_free
        assert mismatches == 0
        assert hits > 0, "no trial collided: the comparison tested nothing"
    finally:
        env.close()


def test_goal_env_compute_reward_vectorized(queries: list[Query] | None) -> None:
    env = _make("TowerArmGoal-v0", queries)
    try:
        obs, _ = env.reset(seed=0)
        assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
        obs, r, _, _, info = env.step(env.action_space.sample())
        u = env.unwrapped
        assert r == u.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        ag = np.stack([obs["achieved_goal"], obs["desired_goal"], obs["achieved_goal"]])
        dg = np.stack([obs["desired_goal"]] * 3)
        infos = np.array([{"collision": False}, {"collision": False}, {"collision": True}])
        far = float(np.linalg.norm(ag[0].astype(float) - dg[0]) > 0.01)
        np.testing.assert_array_equal(u.compute_reward(ag, dg, infos), [-far, 0.0, -far - 1.0])
        assert u.compute_reward(ag[1], dg[1], {"collision": False}) == 0.0
    finally:
        env.close()


def test_info_is_fresh_each_step(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries)
    try:
        obs0, info0 = env.reset(seed=0)
        obs1, _, _, _, info1 = env.step(env.action_space.sample())
        assert info0 is not info1 and info0["link_clearances"] is not info1["link_clearances"]
        assert obs0 is not obs1 and not np.shares_memory(obs0, obs1)
        assert set(info1) >= {"is_success", "collision", "clearance", "manipulability"}
    finally:
        env.close()


def test_planning_problem_of_episode(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries)
    try:
        _, info = env.reset(seed=0, options={"query": 1})
        u = env.unwrapped
        prob = u.planning_problem("task")
        assert prob.world is u.world
        np.testing.assert_allclose(prob.goal, u.goal)
        joint = u.planning_problem("joint")
        np.testing.assert_allclose(joint.start, u.joints)
        assert joint.is_valid(joint.start)
    finally:
        env.close()


def test_vector_env_async(queries: list[Query] | None) -> None:
    kw = {} if queries is None else {"queries": queries}
    venv = gym.make_vec("TowerArm-v0", num_envs=2, vectorization_mode="async", **kw)
    try:
        obs, _ = venv.reset(seed=0)
        assert obs.shape == (2, 23) and obs.dtype == np.float32
        for _ in range(3):
            obs, r, term, trunc, _ = venv.step(venv.action_space.sample())
        assert r.shape == (2,) and np.isfinite(r).all()
    finally:
        venv.close()


def test_rgb_array_render_and_human_fallback(
    queries: list[Query] | None, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    env = _make("TowerArm-v0", queries, render_mode="rgb_array")
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    finally:
        env.close()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make("TowerArm-v0", queries, render_mode="human")
    try:
        with caplog.at_level(logging.WARNING, logger="towerbench.envs.rendering"):
            env.reset(seed=0)
            env.step(env.action_space.sample())
        assert any("no display" in rec.message for rec in caplog.records)
        assert env.unwrapped.last_frame.shape == (240, 320, 3)
    finally:
        env.close()


def _open_clients(ids: list[int]) -> list[int]:
    import pybullet

    return [i for i in ids if pybullet.getConnectionInfo(physicsClientId=i)["isConnected"]]


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def _create_close_cycles(n: int, queries: list[Query] | None) -> tuple[float, list[int]]:
    ids: list[int] = []
    env = _make("TowerArm-v0", queries)  # warm-up: imports, caches
    env.reset(seed=0)
    env.close()
    gc.collect()
    before = _rss_mb()
    for i in range(n):
        env = _make("TowerArm-v0", queries)
        env.reset(seed=i)
        env.step(env.action_space.sample())
        ids.append(env.unwrapped.world.client._client)
        env.close()
    gc.collect()
    return _rss_mb() - before, _open_clients(ids)


def test_create_close_no_leak_short(queries: list[Query] | None) -> None:
    growth, still_open = _create_close_cycles(20, queries)
    assert still_open == []
    assert growth < 30.0


@pytest.mark.slow
def test_create_close_200_cycles_memory_flat(queries: list[Query] | None) -> None:
    growth, still_open = _create_close_cycles(200, queries)
    assert still_open == []
    assert growth < 50.0


def test_bad_arguments_raise_config_errors(queries: list[Query] | None) -> None:
    with pytest.raises(towerbench.errors.ConfigError):
        TowerArmEnv(control_mode="torque", queries=queries)
    with pytest.raises(towerbench.errors.ConfigError):
        TowerArmEnv(reward_type="shaped", queries=queries)


# ------------------------------------------------------------------ API probes: each misuse gives a clear error


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_use_after_close_raises_closed_env_error(env_id: str, queries: list[Query] | None) -> None:
    from gymnasium.error import ClosedEnvironmentError

    env = _make(env_id, queries, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    env.close()  # a second close is a no-op
    calls = {
        "step": lambda: env.step(env.action_space.sample()),
        "reset": lambda: env.reset(seed=0),
        "render": env.render,
        "planning_problem": lambda: env.unwrapped.planning_problem("joint"),
    }
    for method, call in calls.items():
        with pytest.raises(ClosedEnvironmentError, match=rf"{method}\(\) called on a closed") as caught:
            call()
        assert isinstance(caught.value, towerbench.errors.TowerbenchError)


@pytest.mark.parametrize("size", [{"width": 0}, {"height": 0}, {"width": -4}, {"height": 2.5}, {"width": True}])
def test_bad_render_size_rejected_at_construction(size: dict, queries: list[Query] | None) -> None:
    name, value = next(iter(size.items()))
    with pytest.raises(towerbench.errors.ConfigError, match=rf"render {name} must be a positive integer.*{value!r}"):
        TowerArmEnv(render_mode="rgb_array", queries=queries, **size)


def test_small_render_size_renders(queries: list[Query] | None) -> None:
    env = _make("TowerArm-v0", queries, render_mode="rgb_array", width=np.int64(8), height=1)
    try:
        env.reset(seed=0)
        assert env.render().shape == (1, 8, 3)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ({"progress": float("nan")}, "progress must be finite"),
        ({"collision": float("inf")}, "collision must be finite"),
        ({"action": -1.0}, "action must be finite and >= 0"),
        ({"success": "5"}, "success must be a number"),
        ({"singularity_threshold": 0.0}, "singularity_threshold must be > 0"),
        ({"progres": 1.0}, r"unknown reward weight\(s\) \['progres'\]; known: progress, success"),
    ],
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_reward_weights_rejected_at_construction(env_id: str, weights: dict, match: str) -> None:
    with pytest.raises(towerbench.errors.ConfigError, match=match):
        gym.make(env_id, reward_weights=weights)


def test_reward_weights_are_used(queries: list[Query] | None) -> None:
    """Scaling every dense weight scales the dense reward: the weights reach the reward, as floats."""
    base = {"progress": 10.0, "success": 5.0, "collision": 5.0, "singularity": 0.1, "action": 0.01}
    r = []
    for scale in (1, 3):
        env = _make("TowerArm-v0", queries, reward_weights={k: np.float32(v * scale) for k, v in base.items()})
        try:
            env.reset(seed=0, options={"query": 0})
            assert all(type(getattr(env.unwrapped.weights, k)) is float for k in base)
            r.append(env.step(np.full(6, 0.5, np.float32))[1])
        finally:
            env.close()
    assert r[0] != 0.0 and r[1] == pytest.approx(3 * r[0], rel=1e-5)


@pytest.mark.parametrize(
    "kw", [{"dt": "fast"}, {"max_delta": float("nan")}, {"goal_tolerance": 0}, {"clearance_cap": -1}]
)
def test_bad_numeric_arguments_rejected(kw: dict, queries: list[Query] | None) -> None:
    name = next(iter(kw))
    with pytest.raises(towerbench.errors.ConfigError, match=rf"{name} must be a positive finite number"):
        TowerArmEnv(queries=queries, **kw)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_options_validated(env_id: str, queries: list[Query] | None) -> None:
    env = _make(env_id, queries)
    try:
        with pytest.raises(
            towerbench.errors.ConfigError, match=r"unknown reset option\(s\) \['qurey'\]; supported: query"
        ):
            env.reset(options={"qurey": 1})
        with pytest.raises(towerbench.errors.ConfigError, match=rf"region is fixed.*make a new env.*{env_id}"):
            env.reset(options={"region": 3})
        with pytest.raises(towerbench.errors.ConfigError, match="reset options must be a dict"):
            env.reset(options=[("query", 1)])  # type: ignore[arg-type]
        for bad in (-1, 1.0, True, "0"):
            with pytest.raises(towerbench.errors.QueryError, match=r"options\['query'\]"):
                env.reset(options={"query": bad})
        # the documented key: an index picks the query, None draws one under the seed as without options
        _, info = env.reset(options={"query": 2})
        assert info["query"] == 2 and info["query_id"] == env.unwrapped.queries[2].id
        a, info_a = env.reset(seed=5, options={"query": None})
        b, info_b = env.reset(seed=5)
        assert info_a["query"] == info_b["query"] and np.array_equal(_flat(a), _flat(b))
    finally:
        env.close()
