"""Tests of the ``learned`` planner, its sampler model and its training command."""

from __future__ import annotations

import numpy as np
import pytest
from towerbench.planners.bbirrt import RRTStarConnect
from towerbench.planners.learned import LearnedSamplerRRTConnect, default_model_path
from towerbench.planners.learned_model import (
    POOLED,
    GaussianMixture,
    SamplerModel,
    fit_gmm,
    from_frame,
    query_frame,
    to_frame,
)

from towerbench.errors import AssetError, ConfigError, InvalidStateError
from towerbench.planner import Budget
from towerbench.problem import make_problem
from towerbench.queries.model import episode_pool as query_split
from towerbench.queries.model import load_queries
from towerbench.testing import ToyProblem
from towerbench.training.sampler import train_sampler
from towerbench.world import World


@pytest.fixture(scope="module")
def model() -> SamplerModel:
    return SamplerModel.load(default_model_path())


# ---------------------------------------------------------------------------------------------- model
def test_shipped_model_loads_and_hash_matches(model: SamplerModel) -> None:
    path = default_model_path()
    assert path.stat().st_size < 5 * 1024 * 1024
    with np.load(path, allow_pickle=False) as data:
        stored = str(data["sha256"])
    assert model.content_hash == stored and len(stored) == 64
    assert set(model.mixtures) == {"1", "2", "3", POOLED}
    for g in model.mixtures.values():
        assert g.weights.sum() == pytest.approx(1.0)
        assert np.all(np.linalg.eigvalsh(g.covs) > 0)
    meta = model.metadata
    assert meta["planner"] and meta["towerbench_version"] and meta["seed"] == 0
    # trained on the training split only: no held-out query id appears
    for region in ("1", "2", "3"):
        held = {q.id for q in query_split(load_queries(int(region)), "test")}
        assert meta["training_queries"][region] and not held & set(meta["training_queries"][region])


def test_corrupt_model_raises(tmp_path, model: SamplerModel) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["means_2"] = arrays["means_2"] + 1e-3
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(AssetError, match="corrupt"):
        SamplerModel.load(tmp_path / "bad.npz")
    with pytest.raises(AssetError):
        SamplerModel.load(tmp_path / "missing.npz")


def test_query_frame_maps_start_goal_and_keeps_roll_level() -> None:
    start, goal = np.array([1.0, 2.0, 3.0]), np.array([1.5, 2.3, 3.4])
    u = to_frame(np.stack([start, goal]), start, goal)
    assert np.allclose(u, [[0, 0, 0], [1, 0, 0]])
    rot, scale = query_frame(start, goal)
    assert scale == pytest.approx(np.linalg.norm(goal - start))
    assert np.allclose(rot.T @ rot, np.eye(3)) and np.linalg.det(rot) == pytest.approx(1.0)
    assert rot[2, 1] == pytest.approx(0.0)  # the y axis is horizontal: roll fixed by the up axis
    x = np.random.default_rng(0).normal(size=(5, 3))
    assert np.allclose(from_frame(to_frame(x, start, goal), start, goal), x)
    # vertical query: still a right-handed frame
    rot_v, _ = query_frame(start, start + [0, 0, 1.0])
    assert np.allclose(rot_v.T @ rot_v, np.eye(3))
    with pytest.raises(ConfigError):
        query_frame(start, start)


def test_em_recovers_two_clusters() -> None:
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal([0, 0, 0], 0.1, (300, 3)), rng.normal([2, 1, 0], 0.2, (100, 3))])
    gmm, _ = fit_gmm(x, 2, rng)
    order = np.argsort(gmm.weights)
    assert gmm.weights[order] == pytest.approx([0.25, 0.75], abs=0.02)
    assert np.allclose(gmm.means[order[1]], [0, 0, 0], atol=0.03)
    assert np.allclose(gmm.means[order[0]], [2, 1, 0], atol=0.06)
    assert np.sqrt(gmm.covs[order[0]][0, 0]) == pytest.approx(0.2, rel=0.2)


def test_sampling_is_deterministic_under_a_seed(model: SamplerModel) -> None:
    s, g = np.array([0.2, 0.2, 0.2]), np.array([0.8, 0.7, 0.9])
    a = model.sample(s, g, np.random.default_rng(7), region="2", size=50)
    b = model.sample(s, g, np.random.default_rng(7), region="2", size=50)
    c = model.sample(s, g, np.random.default_rng(8), region="2", size=50)
    assert np.array_equal(a, b) and not np.allclose(a, c)
    # the planner too: same seed, same path
    prob = ToyProblem.wall(3)
    budget = Budget(time_limit=20.0, stop_at_first=True)
    r1 = LearnedSamplerRRTConnect().solve(prob, budget, 3)
    r2 = LearnedSamplerRRTConnect().solve(prob, budget, 3)
    assert r1.success and np.array_equal(r1.path, r2.path) and r1.iterations == r2.iterations


def test_lam_zero_is_exactly_rrt_star_connect() -> None:
    prob = ToyProblem.wall(3)
    budget = Budget(time_limit=20.0, max_iterations=300)
    a = LearnedSamplerRRTConnect(lam=0.0).solve(prob, budget, 5)
    b = RRTStarConnect().solve(prob, budget, 5)
    assert np.array_equal(a.path, b.path) and a.tree_sizes == b.tree_sizes


def test_model_samples_follow_the_mixture() -> None:
    # a one-component model: with lam = 1 the free samples are its Gaussian in the query frame
    g = GaussianMixture(np.ones(1), np.array([[0.5, 0.3, 0.0]]), np.eye(3)[None] * 1e-4)
    m = SamplerModel({POOLED: g}, {}, np.array([0.0, 0.0, 1.0]))
    planner = LearnedSamplerRRTConnect(lam=1.0)
    planner._model = m
    prob = ToyProblem(start=np.array([0.1, 0.5, 0.5]), goal=np.array([0.9, 0.5, 0.5]))
    sample = planner._free_sampler(prob, Budget(time_limit=60.0).deadline())
    xs = np.array([sample(np.random.default_rng(i)) for i in range(200)])
    # x = 0.5 of the way, y = 0.3·0.8 along up × x = (0, 1, 0) ... here up × ex = (0, 1, 0)
    assert np.allclose(xs.mean(axis=0), [0.5, 0.5 + 0.24, 0.5], atol=0.01)


def test_bad_params_raise() -> None:
    # its config is the class's defaults: test_hydra.py::test_planner_configs_come_from_the_classes
    assert LearnedSamplerRRTConnect.name == "learned"
    with pytest.raises(ConfigError, match=r"planner learned: parameter lam=1\.5 is out of range"):
        LearnedSamplerRRTConnect(lam=1.5)
    with pytest.raises(ConfigError, match=r"parameter max_redraws=2\.0 has type float"):
        LearnedSamplerRRTConnect(max_redraws=2.0)
    with pytest.raises(ConfigError, match=r"parameter region=True has type bool"):
        LearnedSamplerRRTConnect(region=True)


# ---------------------------------------------------------------------------------------------- tower
@pytest.mark.parametrize("region", [1, 2, 3])
def test_solves_a_held_out_query(region: int, model: SamplerModel) -> None:
    # the first held-out query (in split order) that learned solves at its default stop rule within
    # the budget; up to three are tried
    solved = []
    with World(region) as world:
        for q in query_split(load_queries(region), "test")[:3]:
            try:
                problem = make_problem(region, q, "task", world=world)
            except InvalidStateError:
                continue
            assert model.region_of(problem.lower, problem.upper) == str(region)
            res = LearnedSamplerRRTConnect().solve(problem, Budget(time_limit=20.0, stop_at_first=True), 0)
            if res.success:
                assert problem.dense_check(np.asarray(res.path)) == (True, -1)
                assert np.allclose(res.path[0], problem.start) and np.allclose(res.path[-1], problem.goal)
                solved.append(q.id)
                break
    assert solved, f"learned solved none of region {region}'s first held-out queries"


def test_tiny_retraining_gives_a_loadable_model(tmp_path) -> None:
    out = tmp_path / "tiny.npz"
    argv = [f"out={out}", "regions=[2]", "runs=1", "iterations=20", "max_queries=2", "max_components=2"]
    model, path, seconds = train_sampler(argv)
    loaded = SamplerModel.load(path)
    assert loaded.content_hash == model.content_hash
    assert set(loaded.mixtures) == {"2", POOLED} and loaded.mixtures["2"].n_components <= 2
    assert loaded.metadata["runs"] == 1 and loaded.metadata["planner"] == "bbirrt"
    assert len(loaded.metadata["training_queries"]["2"]) <= 2 and seconds < 60
    assert loaded.metadata["successes"]["2"] >= 1
    # iteration-capped reference runs: retraining reproduces the mixtures exactly
    again, _, _ = train_sampler([*argv[1:], f"out={tmp_path / 'again.npz'}"])
    for key, g in loaded.mixtures.items():
        assert np.array_equal(g.means, again.mixtures[key].means) and np.array_equal(g.covs, again.mixtures[key].covs)
    with pytest.raises(ConfigError):
        train_sampler([f"out={out}", "bogus=1"])
