"""Parametric generator of the lower body of an angle-steel lattice tower.

Geometry conventions (all SI):

* ``z`` is up, the tower axis is the world ``z`` axis, the leg heels at the foot are at
  ``(+-base_width/2, +-base_width/2, 0)``. Legs are numbered counter-clockwise from ``(+, +)``; face ``f``
  lies between legs ``f`` and ``f + 1`` (mod 4).
* Every angle member is an exact L without root fillet: two flange boxes of thickness ``t`` and width
  ``b`` sharing the heel edge. The second flange may be shorter at an end ("cut leg", as fabricated) so
  that the outstanding flanges of members in two adjacent faces do not meet inside a leg's corner.
* Legs: heel outward, the two flanges (exactly 90 degrees apart, symmetric about the corner bisector) lie
  (to within ~0.1 degree, the taper) in the two faces meeting at the corner.
* Bracing lies in the face planes in two layers: "inside" members (struts, the rising-right diagonal of an
  X) lap on the inner side of the leg flange (or of the gusset plate at gusset nodes); "outside" members
  (the rising-left diagonal of an X, the K diagonals) lap on the outer side of the leg flange with their
  outstanding flange pointing outward. Where an inside and an outside member are bolted to each other (X
  crossing, K apex) a filler plate of leg thickness fills the gap. Diagonals meet the leg eccentrically
  (working points ``node_eccentricity`` above/below the strut) so members of one layer never overlap.
* Bolts: head outside (towards ``-n``, the outward face normal side), nut inside, shank protruding
  ``protrusion`` past the nut.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from towerbench.errors import ConfigError
from towerbench.tower.primitives import (
    Box,
    Primitive,
    Quat,
    Vec3,
    _tup,
    box_from_corner,
    cylinder_along,
    frame_quat,
)
from towerbench.tower.sections import AngleSection, section
from towerbench.types import FloatArray

logger = logging.getLogger(__name__)

LEG_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))


@dataclass(frozen=True)
class BoltSpec:
    """Hex bolt dimensions (m).

    Attributes:
        name: ``"M16"`` or ``"M20"``.
        d: Shank diameter.
        across_flats: Head and nut width across flats.
        head_height: Head height.
        nut_height: Nut height.
        protrusion: Shank length past the nut.
    """

    name: str
    d: float
    across_flats: float
    head_height: float
    nut_height: float
    protrusion: float

    @property
    def hex_radius(self) -> float:
        """Circumscribed radius of the hex head/nut (used as the cylinder radius, conservative)."""
        return self.across_flats / np.sqrt(3.0)


BOLT_SPECS: dict[str, BoltSpec] = {
    "M16": BoltSpec("M16", 0.016, 0.024, 0.010, 0.013, 0.015),
    "M20": BoltSpec("M20", 0.020, 0.030, 0.0125, 0.016, 0.018),
}


def bolt_spec(name: str) -> BoltSpec:
    """Look up a bolt size; raises :class:`ConfigError` for unknown sizes."""
    try:
        return BOLT_SPECS[name]
    except KeyError:
        raise ConfigError(f"unknown bolt size {name!r}; known: {', '.join(BOLT_SPECS)}") from None


@dataclass(frozen=True)
class TowerConfig:
    """Parameters of the modelled tower section (SI units).

    Attributes:
        height: Height of the modelled section (m).
        base_width: Distance between leg heels at the foot (m).
        top_width: Distance between leg heels at ``height`` (m).
        panel_heights: Heights of the panels from the foot up (must sum to ``height``).
        bracing: Per panel, ``"X"`` (two crossing diagonals bolted at the crossing) or ``"K"`` (two
            diagonals from the panel's lower leg nodes to the middle of the strut on top of the panel).
        strut_levels: Panel-boundary indices (0 = foot, ``len(panel_heights)`` = top) with horizontal struts.
        gusset_levels: Boundary indices where members connect through gusset plates (need a strut).
        splice_heights: Heights ``z`` where the legs are spliced with outer cover plates.
        leg_section: Leg angle section.
        strut_section: Horizontal strut section.
        diagonal_sections: Diagonal section per panel.
        plate_thickness: Gusset plate thickness (m).
        splice_plate_thickness: Splice cover plate thickness (m).
        splice_plate_length: Splice cover plate length along the leg (m).
        plate_edge: Edge distance of bolts in plates (m).
        bolt_bracing: Bolt size for bracing connections.
        bolt_leg: Bolt size for gusset-to-leg and splice connections.
        bolts_per_end: Bolts at each end of a bracing member at a leg node.
        bolt_pitch: Bolt pitch along members (m).
        bolt_end_distance: Distance from the last bolt to the member end (m).
        leg_gauge: Distance of the bracing bolt line from the leg heel (m).
        gusset_bolt_clearance: Bracing bolts on a gusset lie this far beyond the leg flange tip (m).
        node_eccentricity: Diagonal working points lie this far above/below the node along the leg (m).
        k_eccentricity: K diagonals meet the strut this far either side of its middle (m).
        top_strut_drop: The top strut sits this far below the top of the legs (m).
        corner_clearance: Minimal clearance kept in a leg's corner between adjacent faces (m).
    """

    height: float = 12.0
    base_width: float = 4.0
    top_width: float = 2.4
    panel_heights: tuple[float, ...] = (2.6, 2.4, 2.4, 2.3, 2.3)
    bracing: tuple[str, ...] = ("X", "X", "X", "X", "K")
    strut_levels: tuple[int, ...] = (1, 3, 5)
    gusset_levels: tuple[int, ...] = (1,)
    splice_heights: tuple[float, ...] = (3.25,)
    leg_section: str = "L125x10"
    strut_section: str = "L63x5"
    diagonal_sections: tuple[str, ...] = ("L63x5", "L63x5", "L50x5", "L50x5", "L50x5")
    plate_thickness: float = 0.008
    splice_plate_thickness: float = 0.010
    splice_plate_length: float = 0.5
    plate_edge: float = 0.035
    bolt_bracing: str = "M16"
    bolt_leg: str = "M20"
    bolts_per_end: int = 2
    bolt_pitch: float = 0.05
    bolt_end_distance: float = 0.03
    leg_gauge: float = 0.078
    gusset_bolt_clearance: float = 0.05
    node_eccentricity: float = 0.10
    k_eccentricity: float = 0.10
    top_strut_drop: float = 0.07
    corner_clearance: float = 0.003

    def __post_init__(self) -> None:
        # accept lists (e.g. from Hydra) but store tuples so the config is hashable and immutable
        for name in (
            "panel_heights",
            "bracing",
            "strut_levels",
            "gusset_levels",
            "splice_heights",
            "diagonal_sections",
        ):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def validate(self) -> None:
        """Raise :class:`ConfigError` for inconsistent parameters."""
        n = len(self.panel_heights)
        if self.height <= 0 or self.base_width <= 0 or self.top_width <= 0:
            raise ConfigError("height, base_width and top_width must be positive")
        if n == 0 or any(h <= 0 for h in self.panel_heights):
            raise ConfigError("panel_heights must be a non-empty list of positive heights")
        if abs(sum(self.panel_heights) - self.height) > 1e-6:
            raise ConfigError(f"panel_heights sum to {sum(self.panel_heights)}, height is {self.height}")
        if len(self.bracing) != n or len(self.diagonal_sections) != n:
            raise ConfigError("bracing and diagonal_sections need one entry per panel")
        for p, pat in enumerate(self.bracing):
            if pat not in ("X", "K"):
                raise ConfigError(f"bracing pattern {pat!r} of panel {p} is not 'X' or 'K'")
            if pat == "K" and p + 1 not in self.strut_levels:
                raise ConfigError(f"K panel {p} needs a strut at level {p + 1}")
        if any(k < 1 or k > n for k in self.strut_levels):
            raise ConfigError("strut_levels must be in 1..len(panel_heights)")
        if any(k not in self.strut_levels for k in self.gusset_levels):
            raise ConfigError("every gusset level needs a strut")
        if any(not 0.5 < z < self.height - 0.5 for z in self.splice_heights):
            raise ConfigError("splice_heights must lie inside the section, 0.5 m from its ends")
        if self.bolts_per_end < 1:
            raise ConfigError("bolts_per_end must be >= 1")
        for s in (self.leg_section, self.strut_section, *self.diagonal_sections):
            section(s)
        bolt_spec(self.bolt_bracing)
        bolt_spec(self.bolt_leg)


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
            cylinder_along(
                f"{self.id}/nut", "nut", self.id, o + d1 * ax, ax, spec.nut_height, spec.hex_radius
            ),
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
        return _leg_axis(self.config, leg)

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
        x, y, _, _ = _leg_dirs(self.config, leg)
        return foot + s * z, frame_quat(x, y, z)


# --------------------------------------------------------------------------- geometry helpers


def _half_width(cfg: TowerConfig, z: float) -> float:
    return 0.5 * cfg.base_width + 0.5 * (cfg.top_width - cfg.base_width) * z / cfg.height


def _corner(cfg: TowerConfig, leg: int, z: float) -> FloatArray:
    sx, sy = LEG_SIGNS[leg]
    h = _half_width(cfg, z)
    return np.array([sx * h, sy * h, z])


def _leg_axis(cfg: TowerConfig, leg: int) -> tuple[FloatArray, FloatArray]:
    foot = _corner(cfg, leg, 0.0)
    d = _corner(cfg, leg, cfg.height) - foot
    return foot, d / np.linalg.norm(d)


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v)


def _leg_dirs(cfg: TowerConfig, leg: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Inward frame x, y and the two flange directions of a leg."""
    _, z = _leg_axis(cfg, leg)
    sx, sy = LEG_SIGNS[leg]
    x = np.array([-sx, -sy, 0.0])
    x = _unit(x - np.dot(x, z) * z)
    y = np.cross(z, x)
    return x, y, _unit(x + y), _unit(x - y)


def _face_normal(cfg: TowerConfig, face: int) -> FloatArray:
    """Inward unit normal of face ``face`` (plane through the heel lines of legs face, face+1)."""
    a, b = face, (face + 1) % 4
    foot_a, d = _leg_axis(cfg, a)
    n = _unit(np.cross(_corner(cfg, b, 0.0) - foot_a, d))
    return n if np.dot(n, -foot_a) > 0 else -n


def _in_face_dir(cfg: TowerConfig, leg: int, face: int) -> FloatArray:
    """Unit vector in face ``face``, perpendicular to leg ``leg``, pointing to the face's other leg."""
    other = face if leg == (face + 1) % 4 else (face + 1) % 4
    _, d = _leg_axis(cfg, leg)
    m = _unit(np.cross(_face_normal(cfg, face), d))
    return m if np.dot(m, _corner(cfg, other, 0.0) - _corner(cfg, leg, 0.0)) > 0 else -m


class _Builder:
    """Accumulates members, plates and bolts; holds derived geometry."""

    def __init__(self, cfg: TowerConfig) -> None:
        self.cfg = cfg
        self.leg_sec = section(cfg.leg_section)
        self.members: list[Member] = []
        self.plates: list[Plate] = []
        self.bolts: list[Bolt] = []
        self.levels = tuple(float(z) for z in np.concatenate([[0.0], np.cumsum(cfg.panel_heights)]))
        _, d = _leg_axis(cfg, 0)
        self.dz = float(d[2])  # z per unit arc length (same for all legs)
        self.normals = [_face_normal(cfg, f) for f in range(4)]
        # bolts attached to a gusset, keyed by (leg, face, level), filled while bracing is built
        self.gusset_bolts: dict[tuple[int, int, int], list[int]] = {}

    # ---- frames
    def s_of(self, level: int) -> float:
        return self.levels[level] / self.dz

    def heel(self, leg: int, s: float) -> FloatArray:
        foot, d = _leg_axis(self.cfg, leg)
        return foot + s * d

    def face_point(self, leg: int, face: int, s: float, u: float) -> FloatArray:
        return self.heel(leg, s) + u * _in_face_dir(self.cfg, leg, face)

    def corner_coords(self, leg: int, face: int, p: FloatArray) -> tuple[float, float]:
        """(u, depth) of ``p`` in the corner of ``leg`` seen from ``face``."""
        foot, d = _leg_axis(self.cfg, leg)
        v = p - foot
        v = v - np.dot(v, d) * d
        return float(np.dot(v, _in_face_dir(self.cfg, leg, face))), float(np.dot(v, self.normals[face]))

    # ---- records
    def add_bolt(
        self,
        size: str,
        origin: FloatArray,
        axis: FloatArray,
        grip: tuple[float, float],
        members: Sequence[str],
        plates: Sequence[str] = (),
    ) -> int:
        self.bolts.append(
            Bolt(
                f"bolt{len(self.bolts):04d}",
                size,
                _tup(origin),
                _tup(_unit(axis)),
                (float(grip[0]), float(grip[1])),
                tuple(members),
                tuple(plates),
            )
        )
        return len(self.bolts) - 1


def _trim_for_corner(b: _Builder, m: Member, at_start: bool, leg: int, face: int, inside: bool) -> Member:
    """Shorten flange 1 at one end until it stays clear of the leg's corner (see module doc)."""
    clear = b.cfg.corner_clearance
    trims = list(m.trims)
    k = 0 if at_start else 1
    for _ in range(200):
        m2 = Member(
            m.id, m.kind, m.section, m.start, m.end, m.flange_dirs, (trims[0], trims[1]), m.face, m.leg
        )
        boxes = m2.primitives()
        fl1 = [bx for bx in boxes if bx.name.endswith("flange1")]
        if not fl1:
            return m2
        bx = fl1[0]
        rot, c, h = bx.rotation(), np.asarray(bx.center), np.asarray(bx.half_extents)
        ok = True
        for sgn in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
            u, dep = b.corner_coords(leg, face, c + rot @ (sgn * h))
            if (u - dep if inside else u) < clear:
                ok = False
                break
        if ok:
            return m2
        trims[k] = round(trims[k] + 0.005, 4)
    raise ConfigError(f"cannot clear the corner of leg {leg} for member {m.id}")


@dataclass
class _End:
    """One end of a bracing member: working point and how it connects."""

    wp: FloatArray  # on the face plane
    depth: float  # contact-plane depth (along the inward face normal) of the member's lying face
    leg: int = -1  # leg it bolts to (-1: bolts to another member)
    level: int = -1
    gusset: bool = False


def _brace(
    b: _Builder,
    mid: str,
    kind: str,
    sec: AngleSection,
    face: int,
    ea: _End,
    eb: _End,
    inside: bool,
    heel_up: bool,
) -> tuple[Member, FloatArray, FloatArray, float, float]:
    """Build a bracing member from end ``ea`` to ``eb``.

    Returns the member (without end bolts), the face-plane working line start and unit direction, and the
    working-line positions of the member's start and end cut.
    """
    cfg = b.cfg
    n = b.normals[face]
    wa, wb = ea.wp, eb.wp
    lw = float(np.linalg.norm(wb - wa))
    aw = (wb - wa) / lw
    s_cuts = []
    for end, sign in ((ea, 1.0), (eb, -1.0)):
        if end.leg >= 0 and end.gusset and inside:
            c = float(np.dot(sign * aw, _in_face_dir(cfg, end.leg, face)))
            first = (b.leg_sec.b + cfg.gusset_bolt_clearance - cfg.leg_gauge) / c
            s_bolts = [first + j * cfg.bolt_pitch for j in range(cfg.bolts_per_end)]
        elif end.leg >= 0:
            s_bolts = [(j - 0.5 * (cfg.bolts_per_end - 1)) * cfg.bolt_pitch for j in range(cfg.bolts_per_end)]
        else:
            s_bolts = [0.0]
        s_cuts.append((s_bolts, min(s_bolts) - cfg.bolt_end_distance))
    s_start = s_cuts[0][1]
    s_end = lw - s_cuts[1][1]
    layer = 1.0 if inside else -1.0
    ca = wa + ea.depth * n
    cb = wb + eb.depth * n
    a = _unit(cb - ca)
    nu = layer * n
    nu = _unit(nu - np.dot(nu, a) * a)
    tau = _unit(np.cross(nu, a))
    if (tau[2] > 0) != heel_up:
        tau = -tau
    g = sec.gauge
    lc = float(np.linalg.norm(cb - ca))
    scale = lc / lw  # contact line vs working line length (tilt only; ~1)
    start = ca + s_start * scale * a + g * tau
    end = ca + s_end * scale * a + g * tau
    m = Member(mid, kind, sec.name, _tup(start), _tup(end), (_tup(-tau), _tup(nu)), (0.0, 0.0), face, -1)
    for end_, at_start in ((ea, True), (eb, False)):
        if end_.leg >= 0:
            m = _trim_for_corner(b, m, at_start, end_.leg, face, inside)
    # end bolts at legs
    t_leg, t_p, t_m = b.leg_sec.t, cfg.plate_thickness, sec.t
    for (s_bolts, _), end_, sign in zip(s_cuts, (ea, eb), (1.0, -1.0), strict=True):
        if end_.leg < 0:
            continue
        key = (end_.leg, face, end_.level)
        for s in s_bolts:
            o = end_.wp + sign * s * aw
            if inside and end_.gusset:
                grip = (t_leg, t_leg + t_p + t_m)
            elif inside:
                grip = (0.0, t_leg + t_m)
            else:
                grip = (-t_m, t_leg + (t_p if end_.gusset else 0.0))
            members = (
                (mid,)
                if inside and end_.gusset
                else (
                    mid,
                    _leg_id_at(
                        b,
                        end_.leg,
                        float(np.dot(o - _leg_axis(cfg, end_.leg)[0], _leg_axis(cfg, end_.leg)[1])),
                    ),
                )
            )
            idx = b.add_bolt(cfg.bolt_bracing, o, n, grip, members)
            if end_.gusset:
                b.gusset_bolts.setdefault(key, []).append(idx)
    return m, wa, aw, s_start, s_end


def _leg_id_at(b: _Builder, leg: int, s: float) -> str:
    cuts = [z / b.dz for z in sorted(b.cfg.splice_heights)]
    if not cuts:
        return f"leg{leg}"
    seg = int(np.searchsorted(cuts, s))
    return f"leg{leg}_{seg}"


def _depth_at(ea: _End, eb: _End, frac: float) -> float:
    return (1.0 - frac) * ea.depth + frac * eb.depth


def _line_intersection(p1: FloatArray, d1: FloatArray, p2: FloatArray, d2: FloatArray) -> tuple[float, float]:
    mat = np.column_stack([d1, -d2])
    sol, *_ = np.linalg.lstsq(mat, p2 - p1, rcond=None)
    return float(sol[0]), float(sol[1])


def _filler(
    b: _Builder,
    pid: str,
    origin: FloatArray,
    along: FloatArray,
    face: int,
    thickness: float,
    members: tuple[str, ...],
    size: float = 0.07,
) -> None:
    n = b.normals[face]
    a = _unit(along - np.dot(along, n) * n)
    t = np.cross(n, a)
    corner = origin - 0.5 * size * a - 0.5 * size * t
    box = box_from_corner(pid, "plate", pid, corner, (a, t, n), (size, size, thickness))
    b.plates.append(Plate(pid, "filler", box, members, -1))


def _build_legs(b: _Builder) -> None:
    cfg = b.cfg
    length = cfg.height / b.dz
    cuts = [0.0] + [z / b.dz for z in sorted(cfg.splice_heights)] + [length]
    for leg in range(4):
        _, _, fa, fb = _leg_dirs(cfg, leg)
        for k in range(len(cuts) - 1):
            mid = f"leg{leg}" if len(cuts) == 2 else f"leg{leg}_{k}"
            b.members.append(
                Member(
                    mid,
                    "leg",
                    cfg.leg_section,
                    _tup(b.heel(leg, cuts[k])),
                    _tup(b.heel(leg, cuts[k + 1])),
                    (_tup(fa), _tup(fb)),
                    (0.0, 0.0),
                    -1,
                    leg,
                )
            )


def _build_splices(b: _Builder) -> None:
    cfg = b.cfg
    lsec = b.leg_sec
    spec = bolt_spec(cfg.bolt_leg)
    half = 0.5 * cfg.splice_plate_length
    # two staggered bolt lines per flange; rows symmetric about the joint
    lines = ((0.055, (0.05, 0.13)), (0.100, (0.09, 0.17)))
    for j, z in enumerate(sorted(cfg.splice_heights)):
        s = z / b.dz
        for leg in range(4):
            _, d = _leg_axis(cfg, leg)
            _, _, fa, fb = _leg_dirs(cfg, leg)
            below, above = f"leg{leg}_{j}", f"leg{leg}_{j + 1}"
            for w, other in ((fa, fb), (fb, fa)):
                pid = f"cover_l{leg}_s{j}_{'a' if w is fa else 'b'}"
                corner = b.heel(leg, s - half) + 0.005 * w
                box = box_from_corner(
                    pid,
                    "plate",
                    pid,
                    corner,
                    (w, d, -other),
                    (lsec.b - 0.005, cfg.splice_plate_length, cfg.splice_plate_thickness),
                )
                b.plates.append(Plate(pid, "cover", box, (below, above), leg))
                for u, rows in lines:
                    for v in rows:
                        for sgn in (-1.0, 1.0):
                            if v + spec.hex_radius > half:
                                continue
                            o = b.heel(leg, s + sgn * v) + u * w
                            b.add_bolt(
                                cfg.bolt_leg,
                                o,
                                other,
                                (-cfg.splice_plate_thickness, lsec.t),
                                (below if sgn < 0 else above,),
                                (pid,),
                            )


def _build_bracing(b: _Builder) -> None:
    cfg = b.cfg
    npanel = len(cfg.panel_heights)
    top = npanel
    ecc = cfg.node_eccentricity
    struts: dict[tuple[int, int], tuple[Member, FloatArray, FloatArray, _End, _End]] = {}

    def strut_offset(level: int) -> float:
        return -cfg.top_strut_drop if level == top else 0.0

    def diag_offset(level: int, from_below: bool) -> float:
        base = strut_offset(level) if level in cfg.strut_levels else 0.0
        return base - ecc if from_below else base + ecc

    for face in range(4):
        left, right = face, (face + 1) % 4
        # struts first (K diagonals attach to them)
        ssec = section(cfg.strut_section)
        for level in cfg.strut_levels:
            s = b.s_of(level) + strut_offset(level)
            gus = level in cfg.gusset_levels
            depth = b.leg_sec.t + (cfg.plate_thickness if gus else 0.0)
            ea = _End(b.face_point(left, face, s, cfg.leg_gauge), depth, left, level, gus)
            eb = _End(b.face_point(right, face, s, cfg.leg_gauge), depth, right, level, gus)
            m, wa, aw, _, _ = _brace(b, f"strut_f{face}_l{level}", "strut", ssec, face, ea, eb, True, True)
            b.members.append(m)
            struts[(face, level)] = (m, wa, aw, ea, eb)
        for p in range(npanel):
            dsec = section(cfg.diagonal_sections[p])
            lo, hi = p, p + 1

            def leg_end(leg: int, level: int, from_below: bool, inside: bool, face: int = face) -> _End:
                s = b.s_of(level) + diag_offset(level, from_below)
                gus = level in cfg.gusset_levels
                depth = (b.leg_sec.t + (cfg.plate_thickness if gus else 0.0)) if inside else 0.0
                return _End(b.face_point(leg, face, s, cfg.leg_gauge), depth, leg, level, gus)

            if cfg.bracing[p] == "X":
                r_a, r_b = leg_end(left, lo, False, True), leg_end(right, hi, True, True)
                l_a, l_b = leg_end(right, lo, False, False), leg_end(left, hi, True, False)
                mr, war, awr, _, _ = _brace(
                    b, f"diag_f{face}_p{p}_r", "brace", dsec, face, r_a, r_b, True, False
                )
                ml, wal, awl, _, _ = _brace(
                    b, f"diag_f{face}_p{p}_l", "brace", dsec, face, l_a, l_b, False, False
                )
                b.members += [mr, ml]
                tr, _ = _line_intersection(war, awr, wal, awl)
                lr = float(np.linalg.norm(r_b.wp - r_a.wp))
                d_in = _depth_at(r_a, r_b, tr / lr)
                o = war + tr * awr
                pid = f"filler_f{face}_p{p}"
                _filler(b, pid, o, awr, face, d_in, (mr.id, ml.id))
                b.add_bolt(
                    cfg.bolt_bracing, o, b.normals[face], (-dsec.t, d_in + dsec.t), (mr.id, ml.id), (pid,)
                )
            else:
                sm, swa, saw, sea, seb = struts[(face, hi)]
                sl = float(np.linalg.norm(seb.wp - sea.wp))
                for tag, leg, off in (("kl", left, -cfg.k_eccentricity), ("kr", right, cfg.k_eccentricity)):
                    t_on = 0.5 * sl + off
                    apex = swa + t_on * saw
                    ea = leg_end(leg, lo, False, False)
                    eb = _End(apex, 0.0)
                    mk, _, _, _, _ = _brace(
                        b, f"diag_f{face}_p{p}_{tag}", "brace", dsec, face, ea, eb, False, False
                    )
                    b.members.append(mk)
                    d_in = _depth_at(sea, seb, t_on / sl)
                    pid = f"filler_f{face}_p{p}_{tag}"
                    _filler(b, pid, apex, saw, face, d_in, (mk.id, sm.id))
                    b.add_bolt(
                        cfg.bolt_bracing,
                        apex,
                        b.normals[face],
                        (-dsec.t, d_in + ssec.t),
                        (mk.id, sm.id),
                        (pid,),
                    )


def _build_gussets(b: _Builder) -> None:
    cfg = b.cfg
    lsec = b.leg_sec
    for (leg, face, level), idxs in sorted(b.gusset_bolts.items()):
        s_node = b.s_of(level)
        m = _in_face_dir(cfg, leg, face)
        _, d = _leg_axis(cfg, leg)
        n = b.normals[face]
        heel = b.heel(leg, s_node)
        pid = f"gusset_l{leg}_f{face}_k{level}"
        # gusset-to-leg bolts on the leg gauge line, on the side of the node away from the outside
        # diagonal (which bolts straight through leg flange and gusset)
        outside_v = [
            float(np.dot(np.asarray(b.bolts[i].origin) - heel, d)) for i in idxs if b.bolts[i].grip[0] < 0
        ]
        side = -1.0 if outside_v and np.mean(outside_v) > 0 else 1.0
        leg_bolts = []
        leg_id = _leg_id_at(b, leg, s_node)
        for v in (0.0, side * 0.08, side * 0.16):
            o = heel + v * d + cfg.leg_gauge * m
            leg_bolts.append(
                b.add_bolt(cfg.bolt_leg, o, n, (0.0, lsec.t + cfg.plate_thickness), (leg_id,), (pid,))
            )
        uv = []
        for i in list(idxs) + leg_bolts:
            rel = np.asarray(b.bolts[i].origin) - heel
            uv.append((float(np.dot(rel, m)), float(np.dot(rel, d)), BOLT_SPECS[b.bolts[i].size].hex_radius))
        u_min = lsec.t + cfg.plate_thickness + cfg.corner_clearance + 0.004
        u_max = max(u + cfg.plate_edge for u, _, _ in uv)
        v_min = min(v - cfg.plate_edge for _, v, _ in uv)
        v_max = max(v + cfg.plate_edge for _, v, _ in uv)
        corner = heel + u_min * m + v_min * d + lsec.t * n
        box = box_from_corner(
            pid, "plate", pid, corner, (m, d, n), (u_max - u_min, v_max - v_min, cfg.plate_thickness)
        )
        conn = sorted({mm for i in idxs for mm in b.bolts[i].members} | {leg_id})
        b.plates.append(Plate(pid, "gusset", box, tuple(conn), leg))
        for i in idxs:
            bolt = b.bolts[i]
            b.bolts[i] = Bolt(
                bolt.id, bolt.size, bolt.origin, bolt.axis, bolt.grip, bolt.members, bolt.plates + (pid,)
            )


def generate_tower(cfg: TowerConfig) -> Tower:
    """Generate the tower described by ``cfg`` (deterministic: same config, same tower).

    Raises:
        ConfigError: For inconsistent parameters.
    """
    cfg.validate()
    b = _Builder(cfg)
    _build_legs(b)
    _build_splices(b)
    _build_bracing(b)
    _build_gussets(b)
    logger.debug("tower: %d members, %d plates, %d bolts", len(b.members), len(b.plates), len(b.bolts))
    return Tower(cfg, b.members, b.plates, b.bolts, b.levels)
