"""Unit tests of the BBI-RRT* Connect building blocks: tree, BAS, informed sampler, objective."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from towerbench.planners.common import objective
from towerbench.planners.common.bas import Beetle
from towerbench.planners.common.informed import (
    InformedSampler,
    prunable,
    rotation_to_world,
    sample_unit_ball,
)
from towerbench.planners.common.paths import join_trees, path_length, shortcut
from towerbench.planners.common.rrt_star_connect_core import RRTStarOps
from towerbench.planners.common.tree import Tree

from towerbench.planner import Budget
from towerbench.testing import ToyProblem


def _random_tree(rng: np.random.Generator, dim: int, n: int) -> Tree:
    target = rng.uniform(0, 1, dim)
    tree = Tree(
        rng.uniform(0, 1, dim),
        target=target,
        capacity=4,
        root_q=rng.uniform(-3, 3, 6),
        root_manip=float(rng.uniform(0, 1)),
    )
    for _ in range(n - 1):
        x = rng.uniform(0, 1, dim)
        par = int(rng.integers(tree.n))
        tree.add(
            x, par, tree.cost[par] + np.linalg.norm(x - tree.x[par]), rng.uniform(-3, 3, 6), float(rng.uniform(0, 1))
        )
    return tree


def test_tree_growth_queries_and_sums() -> None:
    rng = np.random.default_rng(0)
    tree = _random_tree(rng, 3, 300)  # capacity 16 → doubled several times
    assert len(tree) == 300
    x = rng.uniform(0, 1, 3)
    d = np.linalg.norm(tree.nodes - x, axis=1)
    assert tree.nearest(x) == int(np.argmin(d))
    assert np.array_equal(tree.near(x, 0.2), np.flatnonzero(d <= 0.2))
    assert np.array_equal(tree.k_nearest(x, 7), np.sort(np.argsort(d)[:7]))
    for i in (0, 17, 299):
        branch = tree.path_indices(i)
        assert branch[0] == 0 and branch[-1] == i
        assert tree.depth[i] == len(branch) - 1
        assert tree.sum_goal[i] == pytest.approx(np.linalg.norm(tree.x[branch] - tree.target, axis=1).sum())
        assert tree.sum_manip[i] == pytest.approx(tree.manip[branch].sum())


def test_rewire_shifts_subtree_and_never_raises() -> None:
    rng = np.random.default_rng(1)
    tree = _random_tree(rng, 2, 200)
    for _ in range(100):
        i = int(rng.integers(1, tree.n))
        sub = set(tree.subtree(i))
        cand = [j for j in range(tree.n) if j not in sub]
        j = int(rng.choice(cand))
        before = tree.costs.copy()
        new_cost = tree.cost[j] + np.linalg.norm(tree.x[i] - tree.x[j])
        tree.rewire(i, j, new_cost)
        assert np.all(tree.costs <= before + 1e-12)
        assert tree.parent[i] == j
        for k in sub:  # branch sums stay exact after the constant-delta update
            branch = tree.path_indices(k)
            assert tree.depth[k] == len(branch) - 1
            assert tree.sum_manip[k] == pytest.approx(tree.manip[branch].sum())


def test_compact_drops_descendants_of_dropped_nodes() -> None:
    tree = Tree(np.zeros(2))
    a = tree.add([1.0, 0.0], 0, 1.0)
    b = tree.add([2.0, 0.0], a, 2.0)
    c = tree.add([0.0, 1.0], 0, 1.0)
    keep = np.array([True, False, True, True])
    old_to_new = tree.compact(keep)
    assert len(tree) == 2
    assert old_to_new[b] == -1 and old_to_new[c] == 1
    assert tree.parents.tolist() == [-1, 0]


def test_bas_converges_in_free_space() -> None:
    rng = np.random.default_rng(2)
    prob = ToyProblem(dim=3)
    beetle = Beetle(prob.start, prob.goal, L_step=0.08, eta=0.1, lower=prob.lower, upper=prob.upper)
    f0 = beetle.f_best
    history = []
    for _ in range(400):
        beetle.update(rng, prob.is_valid)
        history.append(beetle.f_best)
    assert f0 == pytest.approx(np.linalg.norm(prob.goal - prob.start))
    assert np.all(np.diff(history) <= 0.0)  # X_best only moves when F improves
    assert beetle.f_best < 0.003  # within a few mm of the target
    assert beetle.step < 0.08 * math.exp(-0.1 * 20)  # the step has decayed


def test_bas_moves_toward_nearer_antenna_and_respects_obstacles() -> None:
    rng = np.random.default_rng(3)
    prob = ToyProblem.wall(3)
    beetle = Beetle(prob.start, prob.goal, L_step=0.05, eta=0.05, lower=prob.lower, upper=prob.upper)
    probes: list[np.ndarray] = []
    for _ in range(200):
        beetle.update(rng, prob.is_valid, probes)
        assert prob.is_valid(beetle.x_best)
    assert beetle.f_best < np.linalg.norm(prob.goal - prob.start)
    assert len(probes) >= 3 * 200


def test_rotation_maps_e1_to_start_goal_direction() -> None:
    rng = np.random.default_rng(4)
    for n in (2, 3, 6):
        s, g = rng.normal(size=n), rng.normal(size=n)
        c = rotation_to_world(s, g)
        assert np.allclose(c @ c.T, np.eye(n))
        assert np.linalg.det(c) == pytest.approx(1.0)
        assert np.allclose(c[:, 0], (g - s) / np.linalg.norm(g - s))


@pytest.mark.parametrize("n", [3, 6])
def test_informed_samples_inside_and_uniform(n: int) -> None:
    rng = np.random.default_rng(5)
    start, goal = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    sampler = InformedSampler(start, goal)
    c_best = 1.3 * sampler.c_min
    xs = sampler.sample_ellipsoid(c_best, rng, 20000)
    assert sampler.in_ellipsoid(xs, c_best).all()
    # back-transform to the unit ball: uniform ⇔ radius CDF r^n and isotropic directions
    ball = ((xs - sampler.center) @ sampler.rotation) / sampler.radii(c_best)
    r = np.linalg.norm(ball, axis=1)
    assert r.max() <= 1.0 + 1e-9
    assert stats.kstest(r, lambda t: np.clip(t, 0, 1) ** n).pvalue > 0.01
    # each half-space through the centre holds half the mass (no axis preference)
    for k in range(n):
        frac = float(np.mean(ball[:, k] > 0))
        assert abs(frac - 0.5) < 0.02
    # the ellipsoid's semi-axes follow L = diag(c_best/2, √(c_best² − c_min²)/2, …)
    radii = sampler.radii(c_best)
    assert radii[0] == pytest.approx(c_best / 2)
    assert np.allclose(radii[1:], math.sqrt(c_best**2 - sampler.c_min**2) / 2)


def test_informed_bounded_sampler_box_first_and_ellipsoid_first() -> None:
    rng = np.random.default_rng(6)
    lo, hi = np.zeros(3), np.ones(3)
    sampler = InformedSampler(np.full(3, 0.2), np.full(3, 0.8), lo, hi)
    for c_best in (sampler.c_min * 1.05, sampler.c_min * 3.0):  # small: ellipsoid first; large: box first
        xs = np.array([sampler.sample(c_best, rng) for _ in range(2000)])
        assert sampler.in_ellipsoid(xs, c_best).all()
        assert np.all((xs >= lo) & (xs <= hi))
    # box-first sampling is uniform: a sub-box fully inside the ellipsoid gets its volume share
    c_best = sampler.c_min * 3.0
    xs = np.array([sampler.sample(c_best, rng) for _ in range(4000)])
    assert sampler.in_ellipsoid(np.array([[0, 0, 0], [1, 1, 1]]), c_best).all()  # box ⊂ ellipsoid
    frac = float(np.mean(np.all(xs < 0.5, axis=1)))
    assert abs(frac - 0.125) < 0.02


def test_unit_ball_sampler_is_uniform() -> None:
    rng = np.random.default_rng(7)
    pts = sample_unit_ball(4, rng, 20000)
    r = np.linalg.norm(pts, axis=1)
    assert stats.kstest(r, lambda t: np.clip(t, 0, 1) ** 4).pvalue > 0.01


def test_prunable_is_focal_bound() -> None:
    nodes = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]])
    cost = np.array([0.0, 0.5, np.hypot(0.5, 2.0)])
    mask = prunable(nodes, cost, np.array([1.0, 0.0]), c_best=1.5)
    assert mask.tolist() == [False, False, True]


@pytest.mark.parametrize("seed", range(5))
def test_objective_terms_normalized(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dim = 3 if seed % 2 else 6
    tree = _random_tree(rng, dim, int(rng.integers(2, 400)))
    for _ in range(20):
        x_rand = rng.uniform(-1, 2, dim)
        q_r = rng.uniform(-10, 10, 6) if rng.random() < 0.8 else None
        c_r = float(rng.uniform(0, 2))
        step = float(rng.uniform(0.01, 0.5))
        terms = objective.evaluate(
            tree,
            np.arange(tree.n),
            x_rand,
            step,
            float(rng.uniform(0.01, 0.5)),
            float(rng.uniform(0, 1)),
            1.0,
            q_r,
            c_r,
        )
        for arr in (terms.P_bar, terms.R_bar, terms.M_bar):
            assert np.all((arr >= 0.0) & (arr <= 1.0))
        assert np.all(terms.O >= 0.0) and np.all(terms.O <= 2.0)
        # raw P = ‖X_new − X_goal‖ + Σ ancestors; steering never exceeds the step
        dist_goal = np.linalg.norm(terms.x_new - tree.target, axis=1)
        assert np.allclose(terms.P, dist_goal + tree.sum_goal[: tree.n])
        assert np.all(np.linalg.norm(terms.x_new - tree.nodes, axis=1) <= step + 1e-12)


def test_objective_equals_seed_formula_near_goal() -> None:
    tree = Tree(np.zeros(3), target=np.array([0.05, 0.0, 0.0]), root_q=np.zeros(6), root_manip=0.5)
    x_rand = np.array([0.04, 0.0, 0.0])
    terms = objective.evaluate(
        tree, np.arange(1), x_rand, step=0.1, L_step=0.1, alpha=0.3, c_max=1.0, q_rand=np.full(6, 0.1), c_rand=0.7
    )
    assert terms.P_bar[0] == pytest.approx(0.01 / 0.1)  # (P − P_min)/(P_max − P_min) as printed
    assert terms.R[0] == pytest.approx(6 * 0.01)
    assert terms.M[0] == pytest.approx((0.7 + 0.5) / 2)
    assert terms.M_bar[0] == pytest.approx(1 - 0.6)


def test_objective_selection_prefers_manipulability_when_alpha_zero() -> None:
    tree = Tree(np.zeros(2), target=np.array([1.0, 0.0]), root_q=np.zeros(6), root_manip=0.5)
    a = tree.add([0.5, 0.1], 0, 0.5, np.zeros(6), 0.05)  # nearly singular branch
    b = tree.add([0.5, -0.1], 0, 0.5, np.zeros(6), 1.0)  # dexterous branch
    x_rand = np.array([0.6, 0.0])
    pick = objective.select(tree, x_rand, 0.05, 0.05, 0.0, 1.0, None, None, k=0)
    assert pick == b and pick != a


def test_paths_join_and_length() -> None:
    ts = Tree(np.zeros(2))
    i = ts.add([1.0, 0.0], 0, 1.0)
    tg = Tree(np.array([1.0, 1.0]))
    j = tg.add([1.0, 0.0], 0, 1.0)
    path = join_trees(ts, i, tg, j)
    assert path.tolist() == [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
    assert path_length(path) == pytest.approx(2.0)


# ---------------------------------------------------------------------------------------------- deadline
class _CountingRng:
    """Wraps a generator and counts ``uniform`` / ``standard_normal`` draws (one per inner-loop pass)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.draws = 0

    def uniform(self, *args, **kwargs):
        self.draws += 1
        return self.rng.uniform(*args, **kwargs)

    def standard_normal(self, *args, **kwargs):
        self.draws += 1
        return self.rng.standard_normal(*args, **kwargs)

    def random(self, *args, **kwargs):
        return self.rng.random(*args, **kwargs)


def test_inner_loops_stop_at_an_expired_deadline() -> None:
    expired = Budget(time_limit=1.0).deadline(t0=-1e6)
    live = Budget(time_limit=1e6).deadline()
    # BAS: every redraw is rejected; the live deadline lets all 1 + max_redraws draws run, the expired one one
    for deadline, draws in ((live, 51), (expired, 1)):
        beetle = Beetle(np.full(3, 0.5), np.full(3, 0.9), L_step=0.05, eta=0.1, max_redraws=50)
        rng = _CountingRng(0)
        assert beetle.update(rng, lambda x: False, deadline=deadline) is False
        assert rng.draws == draws and beetle.t == 1
    # informed rejection sampling: a small ellipsoid outside the box rejects every try
    for deadline, draws in ((live, 1000), (expired, 1)):
        sampler = InformedSampler(
            np.full(3, 1.5), np.full(3, 1.6), np.zeros(3), np.ones(3), max_tries=1000, deadline=deadline
        )
        rng = _CountingRng(1)
        x = sampler.sample(1.05 * sampler.c_min, rng)
        assert rng.draws == draws and np.all((x >= 0) & (x <= 1))  # the clipped last candidate
    # shortcutting: no attempt after the deadline
    path = np.array([[0.1, 0.1, 0.1], [0.5, 0.9, 0.5], [0.9, 0.9, 0.9], [0.9, 0.1, 0.9]])
    assert np.array_equal(shortcut(path, ToyProblem(3), np.random.default_rng(0), deadline=expired), path)
    assert len(shortcut(path, ToyProblem(3), np.random.default_rng(0), iterations=50, deadline=live)) < len(path)


def test_extend_that_cannot_move_adds_nothing() -> None:
    prob = ToyProblem(3)
    tree = Tree(prob.start, target=prob.goal)
    ops = RRTStarOps(prob, step=1e-300, radius_cap=0.1, gamma=1.0, kinematics=False)
    assert ops.extend(tree, 0, prob.goal) == (-1, False) and tree.n == 1
    assert ops.connect(tree, prob.goal) == -1 and tree.n == 1  # once an endless loop adding nodes in place
    expired = RRTStarOps(prob, 0.05, 0.1, 1.0, kinematics=False, deadline=Budget(1.0).deadline(t0=-1e6))
    assert expired.connect(tree, prob.goal) == -1 and tree.n == 1
