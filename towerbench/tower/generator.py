"""Parametric generator of the lower body of an angle-steel lattice tower.

The parameters are :class:`~towerbench.tower.config.TowerConfig`, the parts it places are in
:mod:`towerbench.tower.parts`, the leg and face frames in :mod:`towerbench.tower.frames`.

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
from dataclasses import dataclass

import numpy as np

from towerbench.errors import ConfigError
from towerbench.tower.config import BOLT_SPECS, TowerConfig, bolt_spec
from towerbench.tower.frames import face_normal, in_face_dir, leg_axis, leg_dirs, unit
from towerbench.tower.parts import Bolt, Member, Plate, Tower
from towerbench.tower.primitives import _tup, box_from_corner
from towerbench.tower.sections import AngleSection, section
from towerbench.types import FloatArray

logger = logging.getLogger(__name__)


class _Builder:
    """Accumulates members, plates and bolts; holds derived geometry."""

    def __init__(self, cfg: TowerConfig) -> None:
        self.cfg = cfg
        self.leg_sec = section(cfg.leg_section)
        self.members: list[Member] = []
        self.plates: list[Plate] = []
        self.bolts: list[Bolt] = []
        self.levels = tuple(float(z) for z in np.concatenate([[0.0], np.cumsum(cfg.panel_heights)]))
        _, d = leg_axis(cfg, 0)
        self.dz = float(d[2])  # z per unit arc length (same for all legs)
        self.normals = [face_normal(cfg, f) for f in range(4)]
        # bolts attached to a gusset, keyed by (leg, face, level), filled while bracing is built
        self.gusset_bolts: dict[tuple[int, int, int], list[int]] = {}

    # ---- frames
    def s_of(self, level: int) -> float:
        return self.levels[level] / self.dz

    def heel(self, leg: int, s: float) -> FloatArray:
        foot, d = leg_axis(self.cfg, leg)
        return foot + s * d

    def face_point(self, leg: int, face: int, s: float, u: float) -> FloatArray:
        return self.heel(leg, s) + u * in_face_dir(self.cfg, leg, face)

    def corner_coords(self, leg: int, face: int, p: FloatArray) -> tuple[float, float]:
        """(u, depth) of ``p`` in the corner of ``leg`` seen from ``face``."""
        foot, d = leg_axis(self.cfg, leg)
        v = p - foot
        v = v - np.dot(v, d) * d
        return float(np.dot(v, in_face_dir(self.cfg, leg, face))), float(np.dot(v, self.normals[face]))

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
                _tup(unit(axis)),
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
        m2 = Member(m.id, m.kind, m.section, m.start, m.end, m.flange_dirs, (trims[0], trims[1]), m.face, m.leg)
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
            c = float(np.dot(sign * aw, in_face_dir(cfg, end.leg, face)))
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
    a = unit(cb - ca)
    nu = layer * n
    nu = unit(nu - np.dot(nu, a) * a)
    tau = unit(np.cross(nu, a))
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
                        float(np.dot(o - leg_axis(cfg, end_.leg)[0], leg_axis(cfg, end_.leg)[1])),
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
    a = unit(along - np.dot(along, n) * n)
    t = np.cross(n, a)
    corner = origin - 0.5 * size * a - 0.5 * size * t
    box = box_from_corner(pid, "plate", pid, corner, (a, t, n), (size, size, thickness))
    b.plates.append(Plate(pid, "filler", box, members, -1))


def _build_legs(b: _Builder) -> None:
    cfg = b.cfg
    length = cfg.height / b.dz
    cuts = [0.0] + [z / b.dz for z in sorted(cfg.splice_heights)] + [length]
    for leg in range(4):
        _, _, fa, fb = leg_dirs(cfg, leg)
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
            _, d = leg_axis(cfg, leg)
            _, _, fa, fb = leg_dirs(cfg, leg)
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
                mr, war, awr, _, _ = _brace(b, f"diag_f{face}_p{p}_r", "brace", dsec, face, r_a, r_b, True, False)
                ml, wal, awl, _, _ = _brace(b, f"diag_f{face}_p{p}_l", "brace", dsec, face, l_a, l_b, False, False)
                b.members += [mr, ml]
                tr, _ = _line_intersection(war, awr, wal, awl)
                lr = float(np.linalg.norm(r_b.wp - r_a.wp))
                d_in = _depth_at(r_a, r_b, tr / lr)
                o = war + tr * awr
                pid = f"filler_f{face}_p{p}"
                _filler(b, pid, o, awr, face, d_in, (mr.id, ml.id))
                b.add_bolt(cfg.bolt_bracing, o, b.normals[face], (-dsec.t, d_in + dsec.t), (mr.id, ml.id), (pid,))
            else:
                sm, swa, saw, sea, seb = struts[(face, hi)]
                sl = float(np.linalg.norm(seb.wp - sea.wp))
                for tag, leg, off in (("kl", left, -cfg.k_eccentricity), ("kr", right, cfg.k_eccentricity)):
                    t_on = 0.5 * sl + off
                    apex = swa + t_on * saw
                    ea = leg_end(leg, lo, False, False)
                    eb = _End(apex, 0.0)
                    mk, _, _, _, _ = _brace(b, f"diag_f{face}_p{p}_{tag}", "brace", dsec, face, ea, eb, False, False)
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
        m = in_face_dir(cfg, leg, face)
        _, d = leg_axis(cfg, leg)
        n = b.normals[face]
        heel = b.heel(leg, s_node)
        pid = f"gusset_l{leg}_f{face}_k{level}"
        # gusset-to-leg bolts on the leg gauge line, on the side of the node away from the outside
        # diagonal (which bolts straight through leg flange and gusset)
        outside_v = [float(np.dot(np.asarray(b.bolts[i].origin) - heel, d)) for i in idxs if b.bolts[i].grip[0] < 0]
        side = -1.0 if outside_v and np.mean(outside_v) > 0 else 1.0
        leg_bolts = []
        leg_id = _leg_id_at(b, leg, s_node)
        for v in (0.0, side * 0.08, side * 0.16):
            o = heel + v * d + cfg.leg_gauge * m
            leg_bolts.append(b.add_bolt(cfg.bolt_leg, o, n, (0.0, lsec.t + cfg.plate_thickness), (leg_id,), (pid,)))
        uv = []
        for i in list(idxs) + leg_bolts:
            rel = np.asarray(b.bolts[i].origin) - heel
            uv.append((float(np.dot(rel, m)), float(np.dot(rel, d)), BOLT_SPECS[b.bolts[i].size].hex_radius))
        u_min = lsec.t + cfg.plate_thickness + cfg.corner_clearance + 0.004
        u_max = max(u + cfg.plate_edge for u, _, _ in uv)
        v_min = min(v - cfg.plate_edge for _, v, _ in uv)
        v_max = max(v + cfg.plate_edge for _, v, _ in uv)
        corner = heel + u_min * m + v_min * d + lsec.t * n
        box = box_from_corner(pid, "plate", pid, corner, (m, d, n), (u_max - u_min, v_max - v_min, cfg.plate_thickness))
        conn = sorted({mm for i in idxs for mm in b.bolts[i].members} | {leg_id})
        b.plates.append(Plate(pid, "gusset", box, tuple(conn), leg))
        for i in idxs:
            bolt = b.bolts[i]
            b.bolts[i] = Bolt(bolt.id, bolt.size, bolt.origin, bolt.axis, bolt.grip, bolt.members, bolt.plates + (pid,))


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
