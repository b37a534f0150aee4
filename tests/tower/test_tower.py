"""Tests of the parametric lattice tower (towerbench.tower)."""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from towerbench.errors import ConfigError, UnknownRegionError
from towerbench.tower import (
    REGION_SPECS,
    Box,
    Cylinder,
    Tower,
    TowerConfig,
    default_tower_config,
    generate_tower,
    get_region,
    region_primitives,
    section,
    urdf_link_names,
    write_tower_urdf,
)


@pytest.fixture(scope="module")
def tower() -> Tower:
    return generate_tower(default_tower_config())


def _local(box: Box, p: np.ndarray) -> np.ndarray:
    return box.rotation().T @ (np.asarray(p) - np.asarray(box.center))


def _segment_passes_through(box: Box, p0: np.ndarray, p1: np.ndarray) -> bool:
    """Segment enters and leaves the box (both ends outside, slab test intersection non-empty)."""
    a, b = _local(box, p0), _local(box, p1)
    h = np.asarray(box.half_extents)
    if np.all(np.abs(a) <= h) or np.all(np.abs(b) <= h):
        return False
    d = b - a
    t0, t1 = 0.0, 1.0
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if abs(a[i]) > h[i]:
                return False
            continue
        lo, hi = sorted(((-h[i] - a[i]) / d[i], (h[i] - a[i]) / d[i]))
        t0, t1 = max(t0, lo), min(t1, hi)
    return t1 > t0


def _obb(p: Box | Cylinder) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h = np.asarray(p.half_extents) if isinstance(p, Box) else np.array([p.radius, p.radius, 0.5 * p.length])
    return np.asarray(p.center), p.rotation(), h


def _penetration(p: Box | Cylinder, q: Box | Cylinder) -> float:
    """SAT overlap depth of two oriented boxes (cylinders as their bounding boxes); <= 0: separated."""
    c1, r1, h1 = _obb(p)
    c2, r2, h2 = _obb(q)
    axes = [r1[:, i] for i in range(3)] + [r2[:, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            a = np.cross(r1[:, i], r2[:, j])
            if np.linalg.norm(a) > 1e-6:
                axes.append(a / np.linalg.norm(a))
    d = c2 - c1
    best = np.inf
    for a in axes:
        best = min(best, np.sum(h1 * np.abs(r1.T @ a)) + np.sum(h2 * np.abs(r2.T @ a)) - abs(d @ a))
        if best <= 0:
            break
    return float(best)


# ------------------------------------------------------------------ sections, config


def test_section_table_and_unknown() -> None:
    s = section("L125x10")
    assert (s.b, s.t) == (0.125, 0.010)
    assert section("L50x5").mass_per_m == pytest.approx(3.77)
    for name in (
        "L40x4",
        "L45x5",
        "L56x5",
        "L63x5",
        "L70x5",
        "L75x6",
        "L80x7",
        "L90x8",
        "L100x10",
        "L110x10",
        "L140x12",
        "L160x14",
    ):
        assert section(name).b > 0
    with pytest.raises(ConfigError):
        section("L999x1")


def test_bad_configs_raise() -> None:
    with pytest.raises(ConfigError):
        generate_tower(dataclasses.replace(default_tower_config(), bracing=("X", "X", "Z", "X", "K")))
    with pytest.raises(ConfigError):
        generate_tower(dataclasses.replace(default_tower_config(), panel_heights=(2.0, 2.0)))
    with pytest.raises(ConfigError):  # K needs a strut on top of its panel
        generate_tower(dataclasses.replace(default_tower_config(), strut_levels=(1, 3), gusset_levels=(1,)))


# ------------------------------------------------------------------ geometry


def test_member_flanges_form_exact_L(tower: Tower) -> None:
    for m in tower.members:
        sec = section(m.section)
        b0, b1 = m.primitives()
        a = m.axis
        w0, w1 = (np.asarray(w) for w in m.flange_dirs)
        assert abs(w0 @ w1) < 1e-9 and abs(w0 @ a) < 1e-9 and abs(w1 @ a) < 1e-9
        for box, w, other, span in (
            (b0, w0, w1, (0.0, m.length)),
            (b1, w1, w0, (m.trims[0], m.length - m.trims[1])),
        ):
            rot = box.rotation()
            ext = 2 * np.asarray(box.half_extents)
            # box axes: width along the flange direction, thickness along the other flange, length along axis
            iw = int(np.argmax(np.abs(rot.T @ w)))
            it = int(np.argmax(np.abs(rot.T @ other)))
            ia = int(np.argmax(np.abs(rot.T @ a)))
            assert abs(abs(rot[:, iw] @ w) - 1) < 1e-9 and abs(abs(rot[:, ia] @ a) - 1) < 1e-9
            assert ext[iw] == pytest.approx(sec.b) and ext[it] == pytest.approx(sec.t)
            assert ext[ia] == pytest.approx(span[1] - span[0])
            # both ends of the heel segment lie on an edge of the box (|x|, |y| at the half extents)
            for s in span:
                loc = np.abs(_local(box, np.asarray(m.start) + s * a))
                h = np.asarray(box.half_extents)
                assert loc[iw] == pytest.approx(h[iw], abs=1e-9) and loc[it] == pytest.approx(h[it], abs=1e-9)
                assert loc[ia] == pytest.approx(h[ia], abs=1e-9)
        # the outstanding flange's heel edge is part of the lying flange's (shared heel edge)
        assert 0.0 <= m.trims[0] < m.length / 2 and 0.0 <= m.trims[1] < m.length / 2


def test_leg_taper_and_orientation(tower: Tower) -> None:
    cfg = tower.config
    legs = [m for m in tower.members if m.kind == "leg"]
    assert {m.section for m in legs} == {"L125x10"}
    for leg in range(4):
        segs = sorted((m for m in legs if m.leg == leg), key=lambda m: m.start[2])
        foot, top = np.asarray(segs[0].start), np.asarray(segs[-1].end)
        assert foot[2] == pytest.approx(0.0) and top[2] == pytest.approx(cfg.height)
        assert np.abs(foot[:2]) == pytest.approx([cfg.base_width / 2] * 2)
        assert np.abs(top[:2]) == pytest.approx([cfg.top_width / 2] * 2)
        # flanges point inward: both flange directions have a negative component along the corner vector
        for w in segs[0].flange_dirs:
            assert np.dot(w, foot * [1, 1, 0]) < 0
            assert abs(np.dot(w, np.sign(foot[:2]) @ np.eye(2, 3))) > 0.99  # each flange ~ along one face
    d_foot = np.linalg.norm(np.subtract(legs[0].start, [m for m in legs if m.leg == 2][0].start))
    assert d_foot == pytest.approx(cfg.base_width * np.sqrt(2))


def test_leg_frame(tower: Tower) -> None:
    for leg in range(4):
        foot, d = tower.leg_axis(leg)
        pos, quat = tower.leg_frame(leg, 3.0)
        rot = Box("x", "leg", "x", (0, 0, 0), quat, (1, 1, 1)).rotation()
        x, z = rot[:, 0], rot[:, 2]
        assert np.allclose(pos, foot + 3.0 * d)
        assert z @ d == pytest.approx(1.0) and d[2] > 0
        inward = -np.array([foot[0], foot[1], 0.0]) / np.linalg.norm(foot[:2])
        assert x @ inward > 0.99 and abs(x @ z) < 1e-12
        assert abs(x[0]) == pytest.approx(abs(x[1]))  # on the corner bisector
    with pytest.raises(ConfigError):
        tower.leg_frame(4, 1.0)


def test_determinism() -> None:
    a = generate_tower(default_tower_config()).primitives()
    b = generate_tower(default_tower_config()).primitives()
    assert a == b
    c = generate_tower(dataclasses.replace(default_tower_config(), top_width=2.2)).primitives()
    assert a != c


def test_bolts_pass_through_connected_parts(tower: Tower) -> None:
    flanges = {m.id: m.primitives() for m in tower.members}
    plates = {p.id: p.box for p in tower.plates}
    for bolt in tower.bolts:
        head, shank, nut = bolt.primitives()
        ax = np.asarray(bolt.axis)
        # from the top of the head (the shank starts at the head's underside, on the stack's face)
        p0 = np.asarray(shank.center) - (0.5 * shank.length + head.length) * ax
        p1 = np.asarray(shank.center) + 0.5 * shank.length * ax
        assert len(bolt.members) + len(bolt.plates) >= 2, bolt
        for mid in bolt.members:
            assert any(_segment_passes_through(bx, p0, p1) for bx in flanges[mid]), (bolt.id, mid)
        for pid in bolt.plates:
            assert _segment_passes_through(plates[pid], p0, p1), (bolt.id, pid)
    # every bracing end is bolted: >= 1 bolt near each end
    for m in tower.members:
        if m.kind == "leg":
            continue
        ts = [np.dot(np.subtract(b.origin, m.start), m.axis) for b in tower.bolts if m.id in b.members]
        assert min(ts) < 0.35 and max(ts) > m.length - 0.35, m.id


def test_no_unrealistic_interpenetration(tower: Tower) -> None:
    prims = tower.primitives()
    conn: dict[str, set[str]] = {b.id: set(b.members) | set(b.plates) for b in tower.bolts}
    conn.update({p.id: set(p.members) for p in tower.plates})
    cent = np.array([p.center for p in prims])
    rad = np.array([np.linalg.norm(_obb(p)[2]) for p in prims])
    dist = np.linalg.norm(cent[:, None] - cent[None], axis=2)
    bad = []
    for i, j in zip(*np.nonzero(np.triu(dist < rad[:, None] + rad[None], 1)), strict=True):
        p, q = prims[i], prims[j]
        if p.member == q.member:
            continue
        connected = q.member in conn.get(p.member, ()) or p.member in conn.get(q.member, ())
        if connected and "shank" in p.name + q.name:
            continue  # holes are not modelled
        if _penetration(p, q) > (1.5e-3 if connected else 1e-3):
            bad.append((p.name, q.name))
    assert not bad, bad[:10]


# ------------------------------------------------------------------ regions


@pytest.mark.parametrize("spec", REGION_SPECS, ids=lambda s: s.name)
def test_region_counts(tower: Tower, spec) -> None:
    region = get_region(spec.id, tower)
    kinds = Counter(tower.member(mid).kind for mid in region.member_ids)
    assert len(region.member_ids) == spec.expected_members
    assert dict(kinds) == dict(spec.expected_kinds)
    thin = [tower.member(mid) for mid in region.member_ids if tower.member(mid).kind != "leg"]
    assert all(section(m.section).name in ("L50x5", "L63x5") for m in thin)
    boxes = [p for p in region_primitives(tower, region) if p.kind in ("leg", "strut", "brace")]
    for bx in boxes:
        ext = sorted(2 * np.asarray(bx.half_extents))
        if bx.kind == "leg":
            assert ext[:2] == pytest.approx([0.010, 0.125])
        else:
            assert ext[0] == pytest.approx(0.005) and ext[1] in (pytest.approx(0.050), pytest.approx(0.063))
    assert min(sorted(2 * np.asarray(bx.half_extents))[0] for bx in boxes) == pytest.approx(0.005)
    if spec.id == 1:
        assert len(region.plate_ids) >= 3 and len(region.bolt_ids) >= 12
    else:
        assert len(region.plate_ids) == 0 and len(region.bolt_ids) >= 4
    if spec.id == 3:
        assert "strut" not in kinds
    # region primitives stay near the shoulder (clipped at 1.5 m + flange width)
    sh = np.asarray(region.shoulder)
    for p in region_primitives(tower, region):
        assert p.distance(sh) <= 1.5 + 0.2


def test_region_lookup() -> None:
    assert get_region("region2").id == 2
    assert get_region("diagonal_node").id == 3
    with pytest.raises(UnknownRegionError, match="1 .*2 .*3"):
        get_region(7)


def test_region_reach_depends_on_config() -> None:
    # a strut at level 2 (z = 5.0 m) comes within reach of region 3: the count is computed, not listed
    cfg = dataclasses.replace(default_tower_config(), strut_levels=(1, 2, 3, 5))
    region = get_region(3, generate_tower(cfg))
    assert len(region.member_ids) == 7


# ------------------------------------------------------------------ URDF


def test_urdf_loads_and_collides(tower: Tower, tmp_path: Path) -> None:
    region = get_region(1, tower)
    prims = region_primitives(tower, region)
    path = tmp_path / "tower.urdf"
    names = write_tower_urdf(path, prims)
    assert names == urdf_link_names(prims)
    assert len(names) == len(region.member_ids) + len(region.plate_ids) + len(region.bolt_ids)
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(str(path), useFixedBase=True)
        assert client.getNumJoints(body) == len(names)
        assert [client.getJointInfo(body, j)[12].decode() for j in range(len(names))] == names
        leg = next(p for p in prims if p.kind == "leg")
        rot = leg.rotation()
        thick_axis = int(np.argmin(leg.half_extents))
        inside = np.asarray(leg.center)
        outside = inside + rot[:, thick_axis] * (leg.half_extents[thick_axis] + 0.010)
        if any(p.distance(outside) < 0.005 for p in prims):  # pick the free side of the flange
            outside = inside - rot[:, thick_axis] * (leg.half_extents[thick_axis] + 0.010)
        sphere = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=0.001)
        probe = client.createMultiBody(baseMass=0, baseCollisionShapeIndex=sphere, basePosition=inside.tolist())
        pts = client.getClosestPoints(body, probe, 0.05)
        assert pts and min(p[8] for p in pts) < 0
        assert names[min(pts, key=lambda p: p[8])[3]] == leg.member
        client.resetBasePositionAndOrientation(probe, outside.tolist(), [0, 0, 0, 1])
        assert client.getClosestPoints(body, probe, 0.005) == ()
    finally:
        client.disconnect()


def test_config_accepts_lists() -> None:
    cfg = TowerConfig(panel_heights=[2.6, 2.4, 2.4, 2.3, 2.3], bracing=["X", "X", "X", "X", "K"])
    assert cfg == default_tower_config() and hash(cfg) == hash(default_tower_config())
