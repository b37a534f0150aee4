"""The planning-problem API in both spaces, query sets and their hashes, typed errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.errors import AssetError, ConfigError, InvalidStateError, QueryError
from towerbench.problem import PlanningProblem, make_problem
from towerbench.problem_api import ProblemAPI
from towerbench.queries.model import Query, load_queries, query_file
from towerbench.robot.fk_compiled import MDH_ROWS, manipulability_compiled
from towerbench.robot.sweep import ARM_CAPSULES, edge_sweeps, sample_geometry_into, segment_sweep
from towerbench.world import World


@pytest.fixture(scope="module")
def world2():
    w = World(2)
    yield w
    w.close()


@pytest.mark.parametrize("region", [1, 2, 3])
def test_query_sets_frozen_and_valid(region: int) -> None:
    queries = load_queries(region)
    assert len(queries) >= 20
    blocked = sum(not q.straight_line_free for q in queries)
    assert blocked > len(queries) / 2  # most need planning
    with World(region) as w:
        for q in queries[:6]:
            prob = PlanningProblem(w, q, "task")
            prob.validate()  # start and goal collision-free with IK on the branch
            assert np.allclose(prob.to_joints(q.start_position), q.start_joints, atol=1e-9)
            assert np.allclose(w.ee_position(q.goal_joints), q.goal_position, atol=1e-9)
            assert prob.is_motion_valid(q.start_position, q.goal_position) == q.straight_line_free


def test_corrupt_query_set_detected(tmp_path) -> None:
    src = query_file(2).parent
    for f in ("region2.json", "index.json"):
        shutil.copy(src / f, tmp_path / f)
    assert len(load_queries(2, directory=tmp_path)) >= 20
    doc = json.loads((tmp_path / "region2.json").read_text())
    doc["queries"][0]["start"]["position"][0] += 1e-6
    (tmp_path / "region2.json").write_text(json.dumps(doc))
    with pytest.raises(AssetError, match="corrupt"):
        load_queries(2, directory=tmp_path)


@pytest.mark.parametrize("space", ["task", "joint"])
def test_problem_api_both_spaces(world2: World, space: str) -> None:
    prob = make_problem(2, 0, space, world=world2)
    assert isinstance(prob, ProblemAPI)
    assert prob.dim == (3 if space == "task" else 6)
    assert prob.lower.shape == prob.upper.shape == (prob.dim,)
    assert prob.is_valid(prob.start) and prob.is_valid(prob.goal)
    rng = np.random.default_rng(0)
    xs = np.array([prob.sample(rng) for _ in range(200)])
    assert np.all((xs >= prob.lower) & (xs <= prob.upper))
    valid = prob.is_valid_batch(xs)
    assert np.array_equal(valid, [prob.is_valid(x) for x in xs])
    assert 0 < valid.mean() < 1
    # kinematics round trip: the start's joints are the query's, the EE is the query's position
    q0 = prob.to_joints(prob.start)
    assert np.allclose(q0, prob.query.start_joints, atol=1e-9)
    assert np.allclose(prob.ee_position(prob.start), prob.query.start_position, atol=1e-9)
    assert prob.manipulability(q0) == pytest.approx(float(rb.manipulability(q0)))
    assert 0 < prob.manipulability(q0) <= prob.manipulability_max
    assert prob.distance(prob.start, prob.start) == 0.0
    assert prob.is_motion_valid(prob.start, prob.start)
    assert prob.clearance(prob.start) >= world2.margin
    # counters move
    before = prob.n_collision_checks, prob.n_motion_checks
    prob.is_motion_valid(prob.start, prob.goal)
    assert prob.n_motion_checks == before[1] + 1 and prob.n_collision_checks > before[0]


def test_motion_steps_never_exceed_sweep(world2: World) -> None:
    for space in ("task", "joint"):
        prob = make_problem(2, 1, space, world=world2)
        qs = prob.edge_joints(prob.start, prob.goal)
        if qs is None:
            continue
        # joint space: the global bound; task space: the (tighter, still conservative) chord bound
        steps = prob.sweep(np.diff(qs, axis=0)) if space == "joint" else edge_sweeps(qs)
        assert steps.max() <= prob.max_sweep + 1e-12
        assert edge_sweeps(qs).max() <= prob.max_sweep + 1e-12
        assert prob.max_sweep < 0.005  # finer than the thinnest (5 mm) flange


def test_joint_and_task_problems_agree(world2: World) -> None:
    t = make_problem(2, 2, "task", world=world2)
    j = make_problem(2, 2, "joint", world=world2)
    assert np.allclose(j.start, t.to_joints(t.start))
    assert np.allclose(j.ee_position(j.goal), t.goal)


def test_invalid_start_raises_typed(world2: World) -> None:
    q = load_queries(2)[0]
    leg = next(p for p in world2.primitives if p.kind == "leg")
    inside = np.asarray(leg.center)
    bad = Query(0, "bad", q.tool_rotation, q.branch, inside, q.goal_position, np.full(6, np.nan), q.goal_joints)
    with pytest.raises(InvalidStateError) as err:
        make_problem(2, bad, "task", world=world2)
    assert err.value.which == "start" and err.value.status == "invalid_start"
    far = Query(
        0, "far", q.tool_rotation, q.branch, q.start_position, q.goal_position + 5.0, q.start_joints, np.full(6, np.nan)
    )
    with pytest.raises(InvalidStateError, match="goal"):
        make_problem(2, far, "task", world=world2)
    q_beyond = np.asarray(rb.JOINT_UPPER) + 0.1  # consistent with its position, but past the limits
    beyond = Query(
        0, "lim", q.tool_rotation, q.branch, world2.ee_position(q_beyond), q.goal_position, q_beyond, q.goal_joints
    )
    with pytest.raises(InvalidStateError, match="joint_limits"):
        make_problem(2, beyond, "joint", world=world2)


def test_bad_query_index_and_space(world2: World) -> None:
    with pytest.raises(QueryError, match="out of range"):
        make_problem(2, 999, world=world2)
    with pytest.raises(ConfigError):
        make_problem(2, 0, "cartesian", world=world2)
    with pytest.raises(QueryError):
        Query.from_dict({"branch": 1, "start": {}, "goal": {}}, "q")


def test_compiled_task_edges_match_reference(world2: World) -> None:
    prob = make_problem(2, 0, "task", world=world2)
    rng = np.random.default_rng(3)
    n_ok = 0
    for _ in range(150):
        a = prob.start + rng.normal(scale=0.05, size=3)
        b = a + rng.normal(scale=0.08, size=3)
        got, ref = prob.edge_joints(a, b), prob.edge_joints_reference(a, b)
        assert (got is None) == (ref is None)
        if got is not None:
            n_ok += 1
            assert got.shape == ref.shape
            assert np.allclose(got, ref, atol=1e-9)
            assert edge_sweeps(got).max() <= prob.max_sweep + 1e-12
    assert n_ok > 30


def test_task_edge_refinement_adds_only_new_samples(world2: World) -> None:
    prob = make_problem(2, 0, "task", world=world2)
    a = prob.start
    b = a + np.array([0.03, -0.02, 0.04])
    t, coarse, status = prob._task_edge.coarse(a, b, prob.max_sweep)
    assert status == 0 and len(coarse) == int(np.ceil(np.linalg.norm(b - a) / prob.max_sweep)) + 1
    qs, new, status = prob._task_edge.refine(a, b, t, coarse, prob.max_sweep)
    assert status == 0 and len(qs) > len(coarse)
    assert np.array_equal(qs[~new], coarse)  # the coarse samples survive, in order, unchanged
    assert np.array_equal(qs, prob.edge_joints(a, b))


def test_chord_sweep_bound_covers_true_motion() -> None:
    # the bound must exceed the largest displacement of any capsule point over the linear joint step,
    # measured on a fine time grid over sampled surface points; steps far larger than the planner's
    cp0, cp1, crad, cframe, _ = ARM_CAPSULES
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(24, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ts = np.linspace(0.0, 1.0, 33)
    for scale in (0.01, 0.05, 0.2):
        for _ in range(40):
            qa = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER)
            qb = qa + rng.normal(scale=scale, size=6)
            bound = edge_sweeps(np.stack([qa, qb]))[0]
            frames = rb.fk_frames(qa + ts[:, None] * (qb - qa))[:, cframe]
            for c in range(len(crad)):
                u = (cp0[c] + np.linspace(0, 1, 5)[:, None, None] * (cp1[c] - cp0[c]) + crad[c] * dirs).reshape(-1, 3)
                pts = np.einsum("tij,kj->tki", frames[:, c, :3, :3], u) + frames[:, c, None, :3, 3]
                assert np.linalg.norm(pts - pts[0], axis=-1).max() <= bound + 1e-12


def test_compiled_segment_sweep_matches_numpy() -> None:
    cp0, cp1, crad, cframe, _ = ARM_CAPSULES
    radii = np.ascontiguousarray(rb.JOINT_UPPER * 0 + 0.5)
    rng = np.random.default_rng(8)
    qs = rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(2, 6))
    geo = []
    for q in qs:
        rr, oo, ends = np.empty((7, 3, 3)), np.empty((7, 3)), np.empty((len(crad), 2, 3))
        sample_geometry_into(np.ascontiguousarray(q), MDH_ROWS, cp0, cp1, cframe, rr, oo, ends)
        geo.append((rr, ends))
    got = segment_sweep(qs[0], qs[1], geo[0][1], geo[1][1], geo[0][0], geo[1][0], crad, cframe, radii)
    assert got == pytest.approx(edge_sweeps(qs, radii)[0], rel=1e-12)


def test_compiled_manipulability_matches_numpy() -> None:
    qs = np.random.default_rng(9).uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(200, 6))
    got = np.array([manipulability_compiled(q) for q in qs])
    assert np.allclose(got, rb.manipulability(qs), rtol=1e-9, atol=1e-15)
    assert manipulability_compiled(np.zeros(6)) == pytest.approx(float(rb.manipulability(np.zeros(6))), abs=1e-15)


@pytest.mark.parametrize("space", ["task", "joint", "task_free"])
def test_single_state_paths_equal_the_batch(world2: World, space: str) -> None:
    """``is_valid``'s one-state path (bounds on floats) answers as ``is_valid_batch``, edge cases included."""
    prob = make_problem(2, 0, space, world=world2)
    rng = np.random.default_rng(1)
    span = prob.upper - prob.lower
    xs = [prob.sample(rng) for _ in range(150)]
    xs += [prob.lower - 1e-9 * span, prob.upper + 1e-9 * span, prob.lower.copy(), prob.upper.copy()]
    bad = prob.start.copy()
    bad[0] = np.nan
    xs.append(bad)
    xs += [prob.lower - 0.2 * span + 1.4 * span * rng.random(prob.dim) for _ in range(50)]  # partly outside
    xs = np.array(xs)
    assert np.array_equal(prob.is_valid_batch(xs), [prob.is_valid(x) for x in xs])
    n0 = prob.n_collision_checks
    prob.is_valid(xs[0])
    assert prob.n_collision_checks == n0 + 1
    # a motion with an end outside the bounds is invalid on either path
    assert not prob.is_motion_valid(prob.start, prob.upper + 0.1 * span)
    assert not prob.is_motion_valid(bad, prob.start)
