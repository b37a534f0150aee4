"""Robot URDF: parses in PyBullet, joint names/types/limits, fixed-joint export, geometry and
self-collision pairs."""

from __future__ import annotations

from xml.etree import ElementTree

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench.robot.geometry import LINK_GEOMETRY, Box, Capsule, base_pose, link_inertia


def _load(tmp_path, **kwargs):
    path = rb.write_robot_urdf(tmp_path / "robot.urdf", **kwargs)
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    body = client.loadURDF(str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    n = client.getNumJoints(body)
    info = {client.getJointInfo(body, j)[1].decode(): client.getJointInfo(body, j) for j in range(n)}
    links = {client.getJointInfo(body, j)[12].decode(): j for j in range(n)}
    return client, body, info, links


@pytest.fixture()
def movable_robot(tmp_path):
    client, body, info, links = _load(tmp_path)
    yield client, body, info, links
    client.disconnect()


def test_joint_names_types_and_limits(movable_robot) -> None:
    client, body, info, links = movable_robot
    expected = {"climb", "lead_screw", "arm_mount", *rb.JOINT_NAMES, "tool_joint"}
    assert set(info) == expected
    assert set(links) == set(rb.LINK_NAMES) - {"mount"}
    assert info["climb"][2] == pybullet.JOINT_PRISMATIC
    assert info["lead_screw"][2] == pybullet.JOINT_PRISMATIC
    assert (info["climb"][8], info["climb"][9]) == pytest.approx(rb.CLIMB_RANGE)
    assert (info["lead_screw"][8], info["lead_screw"][9]) == pytest.approx(rb.LEAD_SCREW_RANGE)
    assert info["arm_mount"][2] == pybullet.JOINT_FIXED
    assert info["tool_joint"][2] == pybullet.JOINT_FIXED
    for i, name in enumerate(rb.JOINT_NAMES):
        j = info[name]
        assert j[2] == pybullet.JOINT_REVOLUTE
        assert j[8] == pytest.approx(rb.JOINT_LOWER[i], abs=1e-9)
        assert j[9] == pytest.approx(rb.JOINT_UPPER[i], abs=1e-9)
        assert j[11] == pytest.approx(rb.VELOCITY_LIMITS[i], abs=1e-9)
        assert j[12].decode() == rb.ARM_LINKS[i]
    assert rb.JOINT_LOWER[0] <= -np.deg2rad(170) and rb.JOINT_UPPER[0] >= np.deg2rad(170)
    assert np.all(rb.ACCEL_LIMITS > 0) and np.all(rb.VELOCITY_LIMITS > 0)


def test_masses_and_inertia(movable_robot) -> None:
    client, body, info, links = movable_robot
    total = 0.0
    for name, j in links.items():
        mass, com, inertia = link_inertia(LINK_GEOMETRY[name])
        assert client.getDynamicsInfo(body, j)[0] == pytest.approx(mass)
        np.testing.assert_allclose(client.getDynamicsInfo(body, j)[3], com, atol=1e-9)
        eig = np.linalg.eigvalsh(inertia)
        assert eig.min() > 0 and eig.max() <= eig.sum() - eig.max() + 1e-12  # triangle inequality
        total += mass
    assert 25.0 < total < 40.0  # ~29 kg: 12 kg body, 3 kg gripper, ~14 kg arm and tool


def test_capsule_inertia_formula() -> None:
    """A capsule with zero-length shaft is a solid sphere: I = 2/5 m r^2 on every axis."""
    from towerbench.robot.geometry import LinkGeometry

    sphere = LinkGeometry("s", (Capsule((0, 0, 0), (0, 0, 1e-12), 0.1),), (1, 1, 1, 1), 2.0)
    _, _, inertia = link_inertia(sphere)
    np.testing.assert_allclose(inertia, np.eye(3) * 0.4 * 2.0 * 0.01, rtol=1e-6)
    box = LinkGeometry("b", (Box((0.1, 0, 0), (0.5, 1.0, 1.5)),), (1, 1, 1, 1), 12.0)
    mass, com, inertia = link_inertia(box)
    np.testing.assert_allclose(com, [0.1, 0, 0])
    np.testing.assert_allclose(np.diag(inertia), [4.0 + 9.0, 1.0 + 9.0, 1.0 + 4.0])


def test_fixed_joint_export(tmp_path) -> None:
    client, body, info, links = _load(tmp_path, climb=3.25, lead_screw=0.1)
    try:
        assert info["climb"][2] == pybullet.JOINT_FIXED
        assert info["lead_screw"][2] == pybullet.JOINT_FIXED
        movable = [n for n, j in info.items() if j[2] != pybullet.JOINT_FIXED]
        assert movable == list(rb.JOINT_NAMES)
        state = client.getLinkState(body, links["base_link"], computeForwardKinematics=True)
        np.testing.assert_allclose(state[4], base_pose(3.25)[:3, 3], atol=1e-9)
        grip = client.getLinkState(body, links["upper_gripper"], computeForwardKinematics=True)
        assert grip[4][2] == pytest.approx(3.25 + 0.35 + 0.1)
    finally:
        client.disconnect()
    root = ElementTree.fromstring(rb.robot_urdf(climb=1.0))
    climb = next(j for j in root.iter("joint") if j.get("name") == "climb")
    assert climb.get("type") == "fixed" and climb.find("origin").get("xyz") == "0 0 1"
    with pytest.raises(ValueError):
        rb.robot_urdf(climb=-1.0)
    with pytest.raises(ValueError):
        rb.robot_urdf(lead_screw=0.5)


def test_platform_stays_outside_the_leg() -> None:
    for name in ("platform", "upper_gripper", "base_link"):
        for prim in LINK_GEOMETRY[name].primitives:
            if isinstance(prim, Box):
                assert prim.center[0] + prim.half_extents[0] <= -0.03 + 1e-12
    # the arm base column, in the mount frame, is also outside
    col = LINK_GEOMETRY["link1"].primitives[0]
    assert base_pose(0.0)[0, 3] + col.radius <= -0.03


def test_capsule_extent_in_pybullet(movable_robot) -> None:
    """A probe sphere just beyond a capsule's end cap is ~gap away (URDF capsule length excludes the caps)."""
    client, body, info, links = movable_robot
    for name in rb.JOINT_NAMES:
        client.resetJointState(body, info[name][0], 0.0)
    probe = client.createMultiBody(0, client.createCollisionShape(pybullet.GEOM_SPHERE, radius=1e-3))
    frames = base_pose(0.0) @ rb.fk_frames(np.zeros(6))
    cap = LINK_GEOMETRY["link2"].primitives[0]  # along +x2 from the shoulder to the elbow
    for gap in (0.01, 0.03):
        local = np.asarray(cap.p1) + np.array([cap.radius + gap, 0.0, 0.0])
        point = frames[2, :3, :3] @ local + frames[2, :3, 3]
        client.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
        pts = client.getClosestPoints(body, probe, 1.0, linkIndexA=links["link2"])
        assert min(p[8] for p in pts) == pytest.approx(gap - 1e-3, abs=1e-4)


def test_self_collision_pairs_are_valid() -> None:
    names = set(rb.LINK_NAMES)
    adjacent = {frozenset(p) for p in rb.LINK_PARENT.items()}
    assert len(rb.SELF_COLLISION_PAIRS) == len(set(map(frozenset, rb.SELF_COLLISION_PAIRS)))
    for a, b in rb.SELF_COLLISION_PAIRS:
        assert a in names and b in names and a != b
        assert frozenset((a, b)) not in adjacent
        assert a in rb.ARM_LINKS or b in rb.ARM_LINKS
    # every arm-link pair three or more joints apart is checked
    for i, a in enumerate(rb.ARM_LINKS[:4]):
        for b in rb.ARM_LINKS[i + 3 :]:
            assert (a, b) in rb.SELF_COLLISION_PAIRS


@pytest.mark.parametrize("q", [np.zeros(6), rb.HOME_Q], ids=["zero", "home"])
@pytest.mark.parametrize("lead_screw", [0.0, 0.3])
def test_no_self_contact_at_reference_configs(tmp_path, q: np.ndarray, lead_screw: float) -> None:
    client, body, info, links = _load(tmp_path, climb=0.0, lead_screw=lead_screw)
    try:
        for name, value in zip(rb.JOINT_NAMES, q, strict=True):
            client.resetJointState(body, info[name][0], float(value))
        for a, b in rb.SELF_COLLISION_PAIRS:
            ia, ib = (-1 if n == "mount" else links[n] for n in (a, b))
            pts = client.getClosestPoints(body, body, 0.005, linkIndexA=ia, linkIndexB=ib)
            assert not pts, (a, b, min(p[8] for p in pts))  # nothing closer than 5 mm
        # the excluded pairs really keep a constant distance (never in contact)
        for a, b, _ in rb.SELF_COLLISION_EXCLUDED:
            pts = client.getClosestPoints(body, body, 0.5, linkIndexA=links[a], linkIndexB=links[b])
            assert min(p[8] for p in pts) > 0.02
    finally:
        client.disconnect()


def test_self_collision_pair_selection_over_random_configs(tmp_path) -> None:
    """Checked pairs are separable (apart at some configuration); excluded ones keep a constant distance."""
    client, body, info, links = _load(tmp_path, climb=0.0)
    try:
        rng = np.random.default_rng(11)
        pairs = list(rb.SELF_COLLISION_PAIRS) + [(a, b) for a, b, _ in rb.SELF_COLLISION_EXCLUDED]
        dist = {pair: [] for pair in pairs}
        for q in rng.uniform(rb.JOINT_LOWER, rb.JOINT_UPPER, size=(60, 6)):
            for name, value in zip(rb.JOINT_NAMES, q, strict=True):
                client.resetJointState(body, info[name][0], float(value))
            client.resetJointState(body, info["lead_screw"][0], float(rng.uniform(*rb.LEAD_SCREW_RANGE)))
            for a, b in pairs:
                pts = client.getClosestPoints(body, body, 2.0, linkIndexA=links[a], linkIndexB=links[b])
                dist[(a, b)].append(min((p[8] for p in pts), default=2.0))
        for pair in rb.SELF_COLLISION_PAIRS:
            assert max(dist[pair]) > 0.0, pair
        for a, b, _ in rb.SELF_COLLISION_EXCLUDED:
            d = np.array(dist[(a, b)])
            assert d.min() > 0.02 and np.ptp(d) < 1e-6, (a, b)
    finally:
        client.disconnect()
