"""The three benchmark regions of the paper's section 4.1, computed from the generated tower.

A region is a climbing position of the robot on one leg. The arm shoulder sits at
``leg_frame(leg, s) * (SHOULDER_OFFSET)``: the platform grips the leg from outside, the arm base is 0.17 m
outside the heel and 0.15 m above the gripping point, the shoulder 0.24 m above the arm base. Members
(angle steels), plates and bolts whose geometry comes within ``reach_radius`` of the shoulder are "in
reach"; the member ids are computed, never hand-listed.

:func:`region_primitives` returns the collision scene of a region: the in-reach members *clipped* to the
part of their heel line within ``clip_radius`` (1.5 m) of the shoulder (each flange box is cut at the same
axial interval, so the result is still an exact L), plus the in-reach plates and bolts, whole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from towerbench.errors import UnknownRegionError
from towerbench.tower.config import TowerConfig
from towerbench.tower.generator import generate_tower
from towerbench.tower.parts import Tower
from towerbench.tower.primitives import Primitive
from towerbench.types import FloatArray

#: Shoulder position in the leg frame (x inward, z along the leg): 0.17 m outside, 0.15 + 0.24 m up.
SHOULDER_OFFSET = (-0.17, 0.0, 0.39)
REACH_RADIUS = 0.95
CLIP_RADIUS = 1.5


@dataclass(frozen=True)
class RegionSpec:
    """The hand-chosen part of a region: where the robot climbs and what should be in reach."""

    id: int
    name: str
    description: str
    leg: int
    s: float
    expected_members: int
    expected_kinds: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class Region:
    """A benchmark region.

    Attributes:
        id: 1..3.
        name: Short name.
        description: The paper's description.
        leg: Leg index the robot climbs.
        climb: Climb position ``s``: arc length (m) along the leg from its foot to the gripping point
            (also available as :attr:`s`).
        shoulder: Arm shoulder position in the world (m).
        reach_radius: Radius (m) used to decide what is in reach.
        member_ids: Ids of the angle-steel members within reach (sorted).
        plate_ids: Ids of the plates within reach (sorted).
        bolt_ids: Ids of the bolts within reach (sorted).
        expected_members: Member count the description implies.
        expected_kinds: ``(kind, count)`` pairs the description implies (legs, struts, braces).
    """

    id: int
    name: str
    description: str
    leg: int
    climb: float
    shoulder: tuple[float, float, float]
    reach_radius: float
    member_ids: frozenset[str]
    plate_ids: frozenset[str]
    bolt_ids: frozenset[str]
    expected_members: int
    expected_kinds: tuple[tuple[str, int], ...]

    @property
    def s(self) -> float:
        """Alias of :attr:`climb`."""
        return self.climb


REGION_SPECS: tuple[RegionSpec, ...] = (
    RegionSpec(
        1,
        "joint",
        "several steel plates, densely distributed bolts, several angle steels "
        "(leg splice and gusset-plate joint of a strut and diagonals of both faces)",
        0,
        2.55,
        8,
        (("leg", 2), ("strut", 2), ("brace", 4)),
    ),
    RegionSpec(
        2,
        "strut_node",
        "one vertical wide angle steel, two horizontal thin and four inclined thin angle steels",
        0,
        7.3,
        7,
        (("leg", 1), ("strut", 2), ("brace", 4)),
    ),
    RegionSpec(
        3,
        "diagonal_node",
        "one vertical wide and four inclined thin angle steels",
        0,
        4.9,
        5,
        (("leg", 1), ("brace", 4)),
    ),
)


def default_tower_config() -> TowerConfig:
    """THE tower configuration of the benchmark (12 m lower body, 4.0 m -> 2.4 m)."""
    return TowerConfig()


def shoulder_point(tower: Tower, leg: int, s: float) -> FloatArray:
    """World position of the arm shoulder when the robot grips leg ``leg`` at ``s``."""
    pos, quat = tower.leg_frame(leg, s)
    return np.asarray(pos) + Rotation.from_quat(quat).as_matrix() @ np.asarray(SHOULDER_OFFSET)


def _min_distance(prims: list[Primitive], p: FloatArray) -> float:
    return min(pr.distance(p) for pr in prims)


def build_region(tower: Tower, spec: RegionSpec, reach_radius: float = REACH_RADIUS) -> Region:
    """Compute what is within reach for one region spec on ``tower``."""
    sh = shoulder_point(tower, spec.leg, spec.s)
    members = frozenset(m.id for m in tower.members if _min_distance(m.primitives(), sh) <= reach_radius)
    plates = frozenset(p.id for p in tower.plates if p.box.distance(sh) <= reach_radius)
    bolts = frozenset(b.id for b in tower.bolts if _min_distance(b.primitives(), sh) <= reach_radius)
    return Region(
        spec.id,
        spec.name,
        spec.description,
        spec.leg,
        spec.s,
        (float(sh[0]), float(sh[1]), float(sh[2])),
        reach_radius,
        members,
        plates,
        bolts,
        spec.expected_members,
        spec.expected_kinds,
    )


def get_region(region: int | str, tower: Tower | None = None) -> Region:
    """A region by id (1..3, also ``"1"``/``"region1"``) or name, on ``tower`` (default: the benchmark's).

    Raises:
        UnknownRegionError: For an unknown id or name (the message lists the valid ones).
    """
    key = str(region).strip().lower().removeprefix("region")
    for spec in REGION_SPECS:
        if key in (str(spec.id), spec.name):
            return build_region(tower if tower is not None else generate_tower(default_tower_config()), spec)
    valid = ", ".join(f"{s.id} ({s.name})" for s in REGION_SPECS)
    raise UnknownRegionError(f"unknown region {region!r}; valid regions: {valid}")


def region_primitives(tower: Tower, region: Region, clip_radius: float = CLIP_RADIUS) -> list[Primitive]:
    """Collision primitives of a region.

    The in-reach members are clipped to the axial interval of their heel line within ``clip_radius`` of
    the shoulder (both flanges at the same interval); in-reach plates and bolts are included whole.
    """
    sh = np.asarray(region.shoulder)
    out: list[Primitive] = []
    for m in tower.members:
        if m.id not in region.member_ids:
            continue
        a, p0 = m.axis, np.asarray(m.start)
        t = float(np.dot(sh - p0, a))
        r2 = clip_radius**2 - float(np.sum((p0 + t * a - sh) ** 2))
        if r2 <= 0:  # the heel line misses the clip sphere: keep the part nearest the shoulder
            lo = hi = t
            half = 0.25
            lo, hi = lo - half, hi + half
        else:
            half = float(np.sqrt(r2))
            lo, hi = t - half, t + half
        out.extend(m.primitives(clip=(max(lo, 0.0), min(hi, m.length))))
    out.extend(p.box for p in tower.plates if p.id in region.plate_ids)
    for b in tower.bolts:
        if b.id in region.bolt_ids:
            out.extend(b.primitives())
    return out
