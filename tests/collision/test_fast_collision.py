"""Tests of the fast conservative collision checker (towerbench.collision)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from towerbench import robot as rb
from towerbench.collision import FastChecker, arm_spheres, box_spheres, capsule_spheres, region_scene
from towerbench.collision.spheres import LINK_FRAME
from towerbench.robot.geometry import Capsule
from towerbench.studies.perf import near_surface_configs, uniform_configs
from towerbench.world import World


@pytest.fixture(scope="module")
def world2():
    w = World(2)
    yield w
    w.close()


@pytest.fixture(scope="module")
def checker2(world2):
    return FastChecker(world2)


def _uniform_in_capsule(rng: np.random.Generator, cap: Capsule, n: int) -> np.ndarray:
    p0, p1, r = np.asarray(cap.p0), np.asarray(cap.p1), cap.radius
    lo, hi = np.minimum(p0, p1) - r, np.maximum(p0, p1) + r
    out = []
    d = p1 - p0
    while sum(len(o) for o in out) < n:
        x = rng.uniform(lo, hi, size=(4 * n, 3))
        t = np.clip((x - p0) @ d / max(d @ d, 1e-30), 0.0, 1.0)
        inside = np.linalg.norm(x - (p0 + t[:, None] * d), axis=1) <= r
        out.append(x[inside])
    return np.concatenate(out)[:n]


def _covered(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii[None]
    return d.min(axis=1) <= 0.0


@pytest.mark.parametrize("inflation", [0.001, 0.002, 0.004])
def test_sphere_cover_contains_every_link(inflation):
    rng = np.random.default_rng(1)
    sp = arm_spheres(inflation)
    assert set(sp.link_names) == set(rb.ARM_LINKS)
    for name in rb.ARM_LINKS:
        centres, radii = sp.link_frame_spheres(name)
        for prim in rb.LINK_GEOMETRY[name].primitives:
            assert isinstance(prim, Capsule)
            pts = _uniform_in_capsule(rng, prim, 20000)
            assert _covered(pts, centres, radii).all(), name
        # and no sphere sticks out more than the bound
        assert radii.max() <= max(p.radius for p in rb.LINK_GEOMETRY[name].primitives) + inflation + 2e-6


def test_capsule_cover_tight_points_and_box_cover():
    rng = np.random.default_rng(2)
    p0, p1, r = np.zeros(3), np.array([0.3, 0.0, 0.0]), 0.05
    c, rad = capsule_spheres(p0, p1, r, 0.002)
    # worst points: on the surface midway between two centres
    mid = 0.5 * (c[:-1] + c[1:])
    ang = rng.uniform(0, 2 * np.pi, len(mid))
    surf = mid + r * np.stack([np.zeros_like(ang), np.cos(ang), np.sin(ang)], 1)
    assert _covered(surf, c, rad).all()
    assert np.all(rad - r <= 0.002 + 2e-6)
    half = np.array([0.1, 0.03, 0.005])
    bc, br = box_spheres((0.1, 0.2, 0.3), half, (0.3, -0.2, 1.0), cell=0.01)
    local = rng.uniform(-half, half, size=(20000, 3))
    from towerbench.robot.geometry import rpy_matrix

    pts = local @ rpy_matrix((0.3, -0.2, 1.0)).T + np.array([0.1, 0.2, 0.3])
    assert _covered(pts, bc, br).all()


def test_compiled_fk_matches_kinematics(checker2):
    rng = np.random.default_rng(3)
    sp = checker2.spheres
    for q in uniform_configs(rng, 20):
        frames = rb.fk_frames(q)
        ref = np.einsum("mij,mj->mi", frames[sp.frame, :3, :3], sp.centers) + frames[sp.frame, :3, 3]
        ref = ref @ checker2.base_pose[:3, :3].T + checker2.base_pose[:3, 3]
        np.testing.assert_allclose(checker2.sphere_centers(q), ref, atol=1e-12)
    # tool spheres ride on the TCP frame: the last tool sphere sits TOOL_LENGTH - 0.012 m beyond the flange
    assert LINK_FRAME["tool"] == 6


def test_region_scene_matches_world(world2):
    scene = region_scene(2)
    np.testing.assert_allclose(scene.base_pose, world2.base_pose, atol=1e-6)
    assert len(scene.primitives) == len(world2.primitives)


def test_batch_equals_single_and_counts(checker2):
    rng = np.random.default_rng(4)
    qs = uniform_configs(rng, 300)
    n0 = checker2.n_checks
    batch = checker2.in_collision_batch(qs)
    single = np.array([checker2.in_collision(q) for q in qs])
    np.testing.assert_array_equal(batch, single)
    assert checker2.n_checks - n0 == 600
    assert 0.2 < batch.mean() < 0.8  # both answers occur: the test can fail
    # edge_free: early exit, agrees with the batch
    edge = qs[0] + np.linspace(0, 1, 50)[:, None] * (qs[1] - qs[0])
    n1 = checker2.n_checks
    assert checker2.edge_free(edge) == (not checker2.in_collision_batch(edge).any())
    assert 1 <= checker2.n_checks - n1 - 50 <= 50


def _near_surface_false_free(region: int, n: int) -> tuple[int, float, float]:
    rng = np.random.default_rng(100 + region)
    with World(region) as w:
        fc = FastChecker(w)
        qs, exact = near_surface_configs(w, n, rng)
        fast = fc.in_collision_batch(qs)
        qu = uniform_configs(rng, 1000)
        eu = w.in_collision_batch(qu)
        fu = fc.in_collision_batch(qu)
    assert 0.2 < exact.mean() < 0.8
    uniform_false_coll = float(np.mean(fu & ~eu))
    assert not np.any(eu & ~fu)
    return int(np.sum(exact & ~fast)), float(np.sum(fast & ~exact) / np.sum(~exact)), uniform_false_coll


@pytest.mark.parametrize("region", [3, 2, 1])
def test_no_false_free_near_surfaces(region):
    false_free, near_false_coll, uniform_false_coll = _near_surface_false_free(region, 2000)
    print(f"region {region}: near-surface false collision {near_false_coll:.3f}, uniform {uniform_false_coll:.4f}")
    assert false_free == 0
    assert uniform_false_coll <= 0.02


def test_min_distance_is_a_lower_bound(world2, checker2):
    rng = np.random.default_rng(5)
    qs = uniform_configs(rng, 200)
    md = checker2.min_distance_batch(qs)
    exact = np.array([world2.clearance(q) for q in qs])
    clear = exact > 0
    assert clear.sum() > 50
    assert np.all(md[clear] <= exact[clear] + 1e-9)
    assert np.all(md[~clear] <= 0.0)
    # and tight: within the inflation plus the cylinder pad
    assert np.median(exact[clear] - md[clear]) < 0.004


def _flange_configs(world: World, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(q 1 mm into a leg flange, q 1 cm in front of it), same tool orientation, IK from the base frame."""
    legs = [p for p in world.primitives if p.kind == "leg"]
    binv = np.linalg.inv(world.base_pose)
    for _ in range(400):
        box = legs[rng.integers(len(legs))]
        rot = box.rotation()
        h = np.asarray(box.half_extents)
        thin = int(np.argmin(h))
        sign = rng.choice([-1.0, 1.0])
        n = sign * rot[:, thin]
        others = [k for k in range(3) if k != thin]
        u = rng.uniform(-0.5, 0.5, 2) * h[others]
        face = np.asarray(box.center) + h[thin] * n + rot[:, others] @ u
        z = -n
        x = np.cross(z, rng.normal(size=3))
        x /= np.linalg.norm(x)
        pose = np.eye(4)
        pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        out = []
        for d in (-0.001, 0.010):
            pose[:3, 3] = face + d * n
            out.append(binv @ pose)
        qs, valid = rb.ik(np.stack(out))
        for b in np.flatnonzero(valid[0] & valid[1]):
            q_in, q_out = qs[0, b], qs[1, b]
            clr = world.link_clearances(q_out)
            if abs(clr[-1] - 0.010) < 2e-4 and clr[:-1].min() > 0.03 and not world.in_collision(q_out):
                return q_in, q_out
    raise AssertionError("no reachable flange approach found")


def test_one_millimetre_into_a_flange_collides_one_centimetre_away_is_free(world2, checker2):
    q_in, q_out = _flange_configs(world2, np.random.default_rng(6))
    assert world2.in_collision(q_in) and not world2.in_collision(q_out)
    assert checker2.in_collision(q_in)
    assert not checker2.in_collision(q_out)
    d_out = checker2.min_distance_batch(q_out[None])[0]
    assert 0.006 < d_out <= 0.010 + 1e-9


def test_full_tower_scene_and_workers_without_pybullet():
    from towerbench import tower as tw
    from towerbench.collision import SceneData

    scene = region_scene(3)
    full = SceneData(tw.generate_tower(tw.default_tower_config()).primitives(), scene.base_pose)
    fc_region, fc_full = FastChecker(scene), FastChecker(full)
    assert fc_full.n_primitives > 1000
    qs = uniform_configs(np.random.default_rng(7), 500)
    # the full tower holds the region's members whole (the region clips them): at least as many collisions
    a, b = fc_region.in_collision_batch(qs), fc_full.in_collision_batch(qs)
    assert np.all(b | ~a)


#: Run in a fresh process with an empty numba cache: warm up, then one timed trial (region 2, query 0).
_COLD_TRIAL = """
import json
from towerbench import kernels
kernels.warm_up()
after_warm = {k: len(d.signatures) for k, d in kernels.dispatchers().items()}
uncovered = [k for k, d in kernels.dispatchers().items()
             if not d.signatures and d.targetoptions.get("inline") != "always"]
from towerbench.planner import Budget, make_planner
from towerbench.problem import make_problem
problem = make_problem(region=2, query=0, space="task")
result = make_planner("bbirrt").solve(problem, Budget(time_limit=2.0), 0)
after_solve = {k: len(d.signatures) for k, d in kernels.dispatchers().items()}
new = {k: after_solve[k] - after_warm[k] for k in after_solve if after_solve[k] != after_warm[k]}
print(json.dumps({"success": bool(result.success), "status": str(result.status), "new": new,
                  "uncovered": uncovered, "n_kernels": len(after_warm)}))
"""

#: Run in a second process on the cache the first one filled: which kernels compiled instead of loading.
_WARM_CACHE = """
import json
from towerbench import kernels
kernels.warm_up()
stats = {k: d.stats for k, d in kernels.dispatchers().items()}
print(json.dumps({"misses": [k for k, s in stats.items() if sum(s.cache_misses.values())],
                  "hits": sum(sum(s.cache_hits.values()) for s in stats.values())}))
"""


def _run_json(code: str, cache_dir: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def cold_cache(tmp_path_factory):
    """``(result of the cold trial, its numba cache dir)``: one fresh process, empty cache."""
    cache = tmp_path_factory.mktemp("numba_cache")
    return _run_json(_COLD_TRIAL, cache), cache


@pytest.mark.slow  # the fixture compiles every kernel from a cold cache (2 min on this 2-core machine)
def test_cold_cache_first_trial_succeeds_and_compiles_nothing_after_warm_up(cold_cache):
    res, _ = cold_cache
    assert res["n_kernels"] >= 20  # the dispatcher scan found the kernel modules
    assert res["uncovered"] == [], f"warm_up() does not compile {res['uncovered']}"
    assert res["new"] == {}, f"kernels compiled during the trial, after warm_up(): {res['new']}"
    assert res["success"], res["status"]


@pytest.mark.slow
def test_second_process_loads_every_kernel_from_the_cache(cold_cache):
    _, cache = cold_cache
    res = _run_json(_WARM_CACHE, cache)
    assert res["misses"] == [], f"compiled again instead of loading from the numba cache: {res['misses']}"
    assert res["hits"] > 0
