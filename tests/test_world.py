"""The world's exact collision checker: margins, broadphase equivalence, export round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench.errors import ConfigError, UnknownRegionError
from towerbench.export import export_region, load_scene
from towerbench.problem import MAX_LINK_RADIUS, joint_sweep_radii
from towerbench.world import World


@pytest.fixture(scope="module")
def world3():
    w = World(3)
    yield w
    w.close()


def _random_configs(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(n, 6))


@pytest.mark.parametrize("region", [1, 2, 3])
def test_broadphase_matches_all_pairs_reference(region: int) -> None:
    with World(region) as w:
        qs = _random_configs(400, region)
        fast = w.in_collision_batch(qs)
        ref = np.array([w.in_collision_reference(q) for q in qs])
        assert np.array_equal(fast, ref)
        assert 0.1 < ref.mean() < 0.9  # both outcomes are exercised
        assert np.array_equal([w.in_collision(q) for q in qs[:50]], ref[:50])


def _flange_touch_config(world: World, gap: float) -> np.ndarray | None:
    """A configuration whose tool tip sits ``gap`` in front of a leg flange face, tool normal to it."""
    rng = np.random.default_rng(0)
    legs = [p for p in world.primitives if p.kind == "leg" and hasattr(p, "half_extents")]
    base_inv = world.base_pose_inv
    for _ in range(400):
        box = legs[rng.integers(len(legs))]
        rot = box.rotation()
        h = np.asarray(box.half_extents)
        k = int(np.argmin(h))  # thickness axis
        sign = rng.choice([-1.0, 1.0])
        normal = sign * rot[:, k]
        others = [i for i in range(3) if i != k]
        offs = sum(rng.uniform(-0.6, 0.6) * h[i] * rot[:, i] for i in others)
        face = np.asarray(box.center) + normal * h[k] + offs
        for branch in range(8):
            t = np.eye(4)
            z = -normal
            x = np.cross([0.0, 0.0, 1.0], z)
            if np.linalg.norm(x) < 1e-6:
                x = np.array([1.0, 0.0, 0.0])
            x /= np.linalg.norm(x)
            t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
            t[:3, 3] = face + normal * gap
            q, ok = rb.ik_branch(base_inv @ t, branch)
            if not ok:
                continue
            # the tool must be the closest link and nothing else near the tower
            far = base_inv @ t
            far[:3, 3] = (base_inv @ np.r_[face + normal * 0.03, 1.0])[:3]
            q_far, ok_far = rb.ik_branch(far, branch)
            if not ok_far:
                continue
            cl = world.link_clearances(q_far)
            if abs(cl[-1] - 0.03) < 5e-4 and cl[:-1].min() > 0.04 and not world.in_collision(q_far):
                return np.asarray(q)
    return None


def test_margin_one_mm_in_collision_one_cm_free(world3: World) -> None:
    assert world3.margin == pytest.approx(0.005)
    q_in = _flange_touch_config(world3, -0.001)
    assert q_in is not None, "no pose with the tool at a leg flange found"
    assert world3.in_collision(q_in)
    assert world3.clearance(q_in) == pytest.approx(-0.001, abs=2e-4)
    q_out = _flange_touch_config(world3, 0.01)
    assert q_out is not None
    assert not world3.in_collision(q_out)
    assert world3.clearance(q_out) == pytest.approx(0.01, abs=2e-4)
    q_margin = _flange_touch_config(world3, 0.004)  # inside the 5 mm margin, not touching
    assert q_margin is not None and world3.in_collision(q_margin)


def test_contacts_name_members(world3: World) -> None:
    q = _flange_touch_config(world3, -0.001)
    contacts = world3.contacts(q)
    assert contacts and all(m.startswith("leg") for _, m, _ in contacts if _ == "tool")


def test_sweep_radii_bound_link_geometry() -> None:
    radii = [p.radius for name in rb.ARM_LINKS for p in rb.LINK_GEOMETRY[name].primitives]
    assert max(radii) <= MAX_LINK_RADIUS
    r = joint_sweep_radii()
    # empirical check: no arm-capsule endpoint is farther from joint axis i than r_i
    qs = _random_configs(500, 7)
    frames = rb.fk_frames(qs)
    tcp = rb.fk(qs)
    link_frames = np.concatenate([frames[:, 1:], tcp[:, None]], axis=1)
    for i in range(6):
        axis_o = frames[:, i + 1, :3, 3]
        axis_z = frames[:, i + 1, :3, 2]
        for k, name in enumerate(rb.ARM_LINKS):
            if k < i:
                continue
            for prim in rb.LINK_GEOMETRY[name].primitives:
                for p in (prim.p0, prim.p1):
                    pw = np.einsum("nij,j->ni", link_frames[:, k], np.r_[p, 1.0])[:, :3] - axis_o
                    d = np.linalg.norm(pw - (pw * axis_z).sum(1, keepdims=True) * axis_z, axis=1) + prim.radius
                    assert d.max() <= r[i] + 1e-9
                    # the curvature term of the chord bound needs r_i to bound the distance from the
                    # frame origin too (robot.sweep)
                    assert (np.linalg.norm(pw, axis=1) + prim.radius).max() <= r[i] + 1e-9


def test_bad_inputs() -> None:
    with pytest.raises(UnknownRegionError, match="7"):
        World(7)
    with pytest.raises(ConfigError):
        World(2, margin=-1.0)
    with pytest.raises(ConfigError):
        World(2, margin=math.nan)


def test_close_disconnects() -> None:
    w = World(3)
    cid = w.client._client
    w.close()
    w.close()  # idempotent
    assert pybullet.getConnectionInfo(physicsClientId=cid)["isConnected"] == 0


def test_export_round_trip(tmp_path, world3: World) -> None:
    path = export_region(3, tmp_path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "towerbench-scene/1"
    assert doc["joint_names"] == list(rb.JOINT_NAMES)
    assert len(doc["queries"]["queries"]) >= 20
    assert np.allclose(doc["robot_base_pose"], world3.base_pose)
    # a fresh bare client loads the exported files
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        tower = c.loadURDF(str(tmp_path / "tower.urdf"), useFixedBase=True)
        robot = c.loadURDF(str(tmp_path / "robot.urdf"), useFixedBase=True)
        assert c.getNumJoints(tower) == len(world3.member_of_link)
        names = [c.getJointInfo(robot, j)[1].decode() for j in range(c.getNumJoints(robot))]
        assert all(n in names for n in rb.JOINT_NAMES)
    finally:
        c.disconnect()
    w2, queries = load_scene(path)
    try:
        qs = _random_configs(300, 11)
        assert np.array_equal(w2.in_collision_batch(qs), world3.in_collision_batch(qs))
        # the primitives read back from the exported URDF are the generator's (to the file's 1e-6 m)
        assert len(w2.primitives) == len(world3.primitives)
        for a, b in zip(w2.primitives, world3.primitives, strict=True):
            assert a.kind == b.kind and a.member == b.member
            assert np.allclose(a.center, b.center, atol=2e-6)
            assert np.allclose(a.rotation(), b.rotation(), atol=1e-6)
        assert np.array_equal(w2.fast_checker().in_collision_batch(qs), world3.fast_checker().in_collision_batch(qs))
        assert np.allclose(w2.base_pose, world3.base_pose)
        assert queries[0].name == doc["queries"]["queries"][0]["name"]
    finally:
        w2.close()
