"""The parts of a generated tower: angle-steel members, plates, bolts, and the :class:`Tower` holding them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from towerbench.errors import ConfigError
from towerbench.tower.config import BOLT_SPECS, TowerConfig
from towerbench.tower.frames import leg_axis, leg_dirs
from towerbench.tower.primitives import Box, Primitive, Quat, Vec3, box_from_corner, cylinder_along, frame_quat
from towerbench.tower.sections import section
from towerbench.types import FloatArray


@dataclass(frozen=True)
class Member:
    """One angle-steel member.

    Attributes:
        id: Unique id, e.g. ``"leg0"``, ``"strut_f1_l3"``, ``"diag_f0_p2_r"``.
        kind: ``"leg"``, ``"strut"`` or ``"brace"``.
        section: Section designation.
        start: Start of the heel line.
        end: End of the heel line.
        flange_dirs: Unit directions of the two flanges from the heel (perpendicular to each other and to
            the axis); flange 0's thickness grows along flange 1's direction and vice versa.
        trims: How much shorter flange 1 is at the start and at the end (cut outstanding leg).
        face: Face index for bracing, -1 for legs.
        leg: Leg index for legs, -1 for bracing.
    """

    id: str
    kind: str
    section: str
    start: Vec3
    end: Vec3
    flange_dirs: tuple[Vec3, Vec3]
    trims: tuple[float, float] = (0.0, 0.0)
    face: int = -1
    leg: int = -1

    @property
    def length(self) -> float:
        """Length of the heel line (m)."""
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    @property
    def axis(self) -> FloatArray:
        """Unit vector from start to end."""
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    def primitives(self, clip: tuple[float, float] | None = None) -> list[Box]:
        """The two flange boxes, optionally clipped to the axial interval ``clip`` (m from start)."""
        sec = section(self.section)
        a = self.axis
        w0, w1 = (np.asarray(w) for w in self.flange_dirs)
        s0 = np.asarray(self.start)
        lo, hi = (0.0, self.length) if clip is None else clip
        out: list[Box] = []
        spans = [(0.0, self.length), (self.trims[0], self.length - self.trims[1])]
        for k, ((a0, a1), (u, v)) in enumerate(zip(spans, ((w0, w1), (w1, w0)), strict=True)):
            b0, b1 = max(a0, lo), min(a1, hi)
            if b1 - b0 <= 1e-9:
                continue
            out.append(
                box_from_corner(
                    f"{self.id}/flange{k}",
                    self.kind,
                    self.id,
                    s0 + b0 * a,
                    (u, v, a),
                    (sec.b, sec.t, b1 - b0),
                )
            )
        return out


@dataclass(frozen=True)
class Plate:
    """A steel plate (gusset, splice cover or filler), a thin box.

    Attributes:
        id: Unique id.
        role: ``"gusset"``, ``"cover"`` or ``"filler"``.
        box: Geometry (``kind == "plate"``).
        members: Ids of the members it connects.
        leg: Leg index it is attached to (-1 for fillers).
    """

    id: str
    role: str
    box: Box
    members: tuple[str, ...]
    leg: int = -1


@dataclass(frozen=True)
class Bolt:
    """A hex bolt with nut.

    Attributes:
        id: Unique id.
        size: ``"M16"`` / ``"M20"``.
        origin: Reference point on the bolt axis (m).
        axis: Unit vector from head to nut.
        grip: ``(d_min, d_max)``: positions along ``axis`` from ``origin`` of the clamped stack's faces.
        members: Ids of the members it passes through.
        plates: Ids of the plates it passes through.
    """

    id: str
    size: str
    origin: Vec3
    axis: Vec3
    grip: tuple[float, float]
    members: tuple[str, ...]
    plates: tuple[str, ...] = ()

    def primitives(self) -> list[Primitive]:
        """Head, shank and nut cylinders (hex head/nut as circumscribed cylinders)."""
        spec = BOLT_SPECS[self.size]
        o, ax = np.asarray(self.origin), np.asarray(self.axis)
        d0, d1 = self.grip
        shank_len = d1 - d0 + spec.nut_height + spec.protrusion
        return [
            cylinder_along(
                f"{self.id}/head",
                "bolt_head",
                self.id,
                o + (d0 - spec.head_height) * ax,
                ax,
                spec.head_height,
                spec.hex_radius,
            ),
            cylinder_along(f"{self.id}/shank", "bolt_shank", self.id, o + d0 * ax, ax, shank_len, spec.d / 2),
            cylinder_along(f"{self.id}/nut", "nut", self.id, o + d1 * ax, ax, spec.nut_height, spec.hex_radius),
        ]


@dataclass
class Tower:
    """A generated tower: members, plates and bolts.

    Attributes:
        config: The config it was generated from.
        members: Angle-steel members.
        plates: Gusset, cover and filler plates.
        bolts: Bolts.
        levels: Heights ``z`` of the panel boundaries.
    """

    config: TowerConfig
    members: list[Member]
    plates: list[Plate]
    bolts: list[Bolt]
    levels: tuple[float, ...]
    _index: dict[str, Member] = field(default_factory=dict, repr=False)

    def member(self, member_id: str) -> Member:
        """Member by id (``KeyError`` if absent)."""
        if not self._index:
            self._index.update({m.id: m for m in self.members})
        return self._index[member_id]

    def primitives(self) -> list[Primitive]:
        """All primitives: member flanges, then plates, then bolts (deterministic order)."""
        out: list[Primitive] = []
        for m in self.members:
            out.extend(m.primitives())
        out.extend(p.box for p in self.plates)
        for b in self.bolts:
            out.extend(b.primitives())
        return out

    def leg_axis(self, leg: int) -> tuple[FloatArray, FloatArray]:
        """Foot point and unit upward direction of leg ``leg``'s heel line."""
        return leg_axis(self.config, leg)

    @property
    def leg_length(self) -> float:
        """Arc length of a leg's heel line from foot to top (m)."""
        foot, d = self.leg_axis(0)
        return self.config.height / float(d[2])

    def leg_frame(self, leg: int, s: float) -> tuple[FloatArray, Quat]:
        """Frame on leg ``leg`` at arc length ``s`` from its foot.

        Origin on the heel line, z along the leg (upward), x towards the tower interior (the horizontal
        corner bisector projected perpendicular to the leg), y = z x x.

        Raises:
            ConfigError: For a leg index outside 0..3 or ``s`` outside the leg.
        """
        if leg not in range(4):
            raise ConfigError(f"leg must be 0..3, got {leg}")
        if not 0.0 <= s <= self.leg_length:
            raise ConfigError(f"s={s} outside leg length {self.leg_length:.3f}")
        foot, z = self.leg_axis(leg)
        x, y, _, _ = leg_dirs(self.config, leg)
        return foot + s * z, frame_quat(x, y, z)
