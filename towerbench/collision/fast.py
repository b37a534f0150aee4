"""Fast conservative collision checker: the arm as covering spheres, the tower as exact primitives.

:class:`FastChecker` answers the same question as :meth:`towerbench.world.World.in_collision` (arm links
vs. the tower within ``margin``, ``SELF_COLLISION_PAIRS`` within ``self_margin``) without PyBullet:

* the arm is replaced by the sphere cover of :mod:`.spheres`, which *contains* every link, so every
  distance computed here is a lower bound of the true one — the checker may report a collision that the
  exact geometry does not have (a "false collision"), never the reverse;
* the tower primitives (boxes, cylinders) are kept exact: sphere vs. primitive uses the exact signed
  distance of the box/cylinder at the sphere centre minus the radius;
* broadphase: a uniform grid over the arm's workspace (base frame) lists, per cell, every primitive whose
  signed distance from the cell centre is at most ``half_diagonal + R_max + margin``. Because an exact SDF
  is 1-Lipschitz, a primitive not listed for the cell of a sphere centre is farther than
  ``R_max + margin`` from it, so it cannot collide with that sphere: one cell lookup per sphere suffices;
* self-collision: arm–platform pairs use the same grid scheme over the static platform primitives (in the
  base frame) with ``self_margin``; arm–arm pairs test link bounding spheres, then the *exact*
  capsule–capsule (segment–segment) distance — the arm links are capsules, and the sphere cover would
  turn the designed ~1 cm fold clearances (link2–link4, link3–link5) into false collisions (4 % of a
  uniform sample with spheres, 0.5 % with exact capsules, at ``max_inflation`` 2 mm).

Everything runs in numba kernels batched over configurations (``cache=True``, no fastmath).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numba import njit

from towerbench import robot as rb
from towerbench.collision.order import bisection_order
from towerbench.collision.spheres import DEFAULT_MAX_INFLATION, LINK_FRAME, ArmSpheres, arm_spheres
from towerbench.errors import ConfigError
from towerbench.robot import geometry as geo
from towerbench.robot.fk_compiled import MDH_ROWS, fk_into
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.tower import primitives as tp
from towerbench.types import BoolArray, FloatArray

#: Broadphase grid cell edge (m).
DEFAULT_CELL = 0.03
#: Upper-gripper lift (m) the world loads the robot with (``robot_urdf(lead_screw=0.0)``).
LEAD_SCREW = 0.0
_BOX, _CYL = 0, 1
#: Padding (m) of every cylinder's radius and half length. PyBullet's URDF loader turns a ``<cylinder>``
#: into a convex hull of its rim points with a 1 mm collision margin *added outward*
#: (``gUrdfDefaultCollisionMargin``), so the exact checker's cylinders reach up to ~1 mm beyond the
#: nominal one (measured: bolts 0.3 mm closer than the nominal SDF). The padded cylinder contains it.
CYLINDER_PAD = 0.001


class SceneLike(Protocol):
    """What the checker reads from a world: :class:`towerbench.world.World` and :class:`SceneData` fit."""

    primitives: list[tp.Primitive]
    base_pose: FloatArray
    margin: float
    self_margin: float


@dataclass(frozen=True)
class SceneData:
    """Plain, picklable scene description (for worker processes and the full-tower benchmark).

    Attributes:
        primitives: Tower primitives in the world frame.
        base_pose: 4×4 world pose of the arm base (MDH frame 0).
        margin: Arm–tower margin (m).
        self_margin: Self-collision margin (m).
    """

    primitives: list[tp.Primitive]
    base_pose: FloatArray
    margin: float = 0.005
    self_margin: float = 0.002


def scene_data(world: SceneLike) -> SceneData:
    """The :class:`SceneData` of a world (no PyBullet access)."""
    return SceneData(list(world.primitives), np.array(world.base_pose, float), world.margin, world.self_margin)


def region_scene(region: int | str, margin: float = 0.005, self_margin: float = 0.002) -> SceneData:
    """The scene of a benchmark region computed without PyBullet (same data a :class:`World` loads)."""
    from towerbench import tower as tw
    from towerbench.world import pose_matrix

    tower = tw.generate_tower(tw.default_tower_config())
    reg = tw.get_region(region, tower)
    pos, quat = tower.leg_frame(reg.leg, 0.0)
    base = pose_matrix(pos, quat) @ geo.base_pose(reg.climb)
    return SceneData(tw.region_primitives(tower, reg), base, margin, self_margin)


# ------------------------------------------------------------------------------------------ numba kernels
@njit(cache=True, inline="always")
def _sdf(j: int, kind: np.ndarray, rot: np.ndarray, ctr: np.ndarray, par: np.ndarray,
         px: float, py: float, pz: float) -> float:
    """Exact signed distance from a point to primitive ``j`` (box or z-axis cylinder)."""
    dx = px - ctr[j, 0]
    dy = py - ctr[j, 1]
    dz = pz - ctr[j, 2]
    lx = rot[j, 0, 0] * dx + rot[j, 1, 0] * dy + rot[j, 2, 0] * dz
    ly = rot[j, 0, 1] * dx + rot[j, 1, 1] * dy + rot[j, 2, 1] * dz
    lz = rot[j, 0, 2] * dx + rot[j, 1, 2] * dy + rot[j, 2, 2] * dz
    if kind[j] == 0:
        qx = abs(lx) - par[j, 0]
        qy = abs(ly) - par[j, 1]
        qz = abs(lz) - par[j, 2]
        ox = max(qx, 0.0)
        oy = max(qy, 0.0)
        oz = max(qz, 0.0)
        return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)
    qr = math.sqrt(lx * lx + ly * ly) - par[j, 0]
    qz = abs(lz) - par[j, 1]
    orr = max(qr, 0.0)
    oz = max(qz, 0.0)
    return math.sqrt(orr * orr + oz * oz) + min(max(qr, qz), 0.0)


@njit(cache=True, inline="always")
def _sphere_world(q, mdh, sc, sf, rr, oo, out) -> None:  # noqa: ANN001
    fk_into(q, mdh, rr, oo)
    for i in range(sc.shape[0]):
        f = sf[i]
        for r in range(3):
            out[i, r] = rr[f, r, 0] * sc[i, 0] + rr[f, r, 1] * sc[i, 1] + rr[f, r, 2] * sc[i, 2] + oo[f, r]


@njit(cache=True)
def _sphere_world_py(q, mdh, sc, sf, rr, oo, out) -> None:  # noqa: ANN001
    """Callable-from-Python wrapper of the (inlined) sphere FK."""
    _sphere_world(q, mdh, sc, sf, rr, oo, out)


@njit(cache=True)
def _cell_of(px, py, pz, gmeta, gdims) -> int:  # noqa: ANN001
    """Grid cell index of a point, or -1 outside the grid."""
    ix = int(math.floor((px - gmeta[0]) * gmeta[3]))
    iy = int(math.floor((py - gmeta[1]) * gmeta[3]))
    iz = int(math.floor((pz - gmeta[2]) * gmeta[3]))
    if ix < 0 or iy < 0 or iz < 0 or ix >= gdims[0] or iy >= gdims[1] or iz >= gdims[2]:
        return -1
    return (ix * gdims[1] + iy) * gdims[2] + iz


@njit(cache=True)
def _spheres_hit(pw, sr, sl, margin, grid) -> bool:  # noqa: ANN001
    """Whether any sphere comes within ``margin`` of a primitive of ``grid`` (allowed for its link).

    The grid loop is written out here rather than in a per-sphere helper: passing a dozen arrays to a
    non-inlined call costs a reference-count round trip each, which dominated the check (~10x slower).
    """
    kind, rot, ctr, par, gmeta, gdims, gstart, gitems, gbits, allowed = grid
    for i in range(pw.shape[0]):
        px = pw[i, 0]
        py = pw[i, 1]
        pz = pw[i, 2]
        lim = sr[i] + margin
        lk = sl[i] if allowed.shape[0] > 1 else 0
        cell = _cell_of(px, py, pz, gmeta, gdims)
        if cell < 0:  # outside the grid (cannot happen within the workspace bound): brute force
            for j in range(kind.shape[0]):
                if allowed[lk, j] and _sdf(j, kind, rot, ctr, par, px, py, pz) < lim:
                    return True
            continue
        # a packed occupancy bitset (a few kB, cache resident) answers the common empty-cell case
        if (gbits[cell >> 3] >> (cell & 7)) & 1 == 0:
            continue
        for t in range(gstart[cell], gstart[cell + 1]):
            j = gitems[t]
            if allowed[lk, j] and _sdf(j, kind, rot, ctr, par, px, py, pz) < lim:
                return True
    return False


@njit(cache=True)
def _seg_dist2(p, q, a, b) -> float:  # noqa: ANN001
    """Squared distance between segment ``a`` (``p[a]``-``q[a]``) and segment ``b`` (``p[b]``-``q[b]``).

    Closest points of two segments (Ericson, *Real-Time Collision Detection*, 5.1.9), exact up to
    round-off, with the degenerate (point) and parallel cases handled.
    """
    d1x = q[a, 0] - p[a, 0]
    d1y = q[a, 1] - p[a, 1]
    d1z = q[a, 2] - p[a, 2]
    d2x = q[b, 0] - p[b, 0]
    d2y = q[b, 1] - p[b, 1]
    d2z = q[b, 2] - p[b, 2]
    rx = p[a, 0] - p[b, 0]
    ry = p[a, 1] - p[b, 1]
    rz = p[a, 2] - p[b, 2]
    aa = d1x * d1x + d1y * d1y + d1z * d1z
    ee = d2x * d2x + d2y * d2y + d2z * d2z
    ff = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if aa <= eps and ee <= eps:
        s = 0.0
        t = 0.0
    elif aa <= eps:
        s = 0.0
        t = min(max(ff / ee, 0.0), 1.0)
    else:
        cc = d1x * rx + d1y * ry + d1z * rz
        if ee <= eps:
            t = 0.0
            s = min(max(-cc / aa, 0.0), 1.0)
        else:
            bb = d1x * d2x + d1y * d2y + d1z * d2z
            den = aa * ee - bb * bb
            s = min(max((bb * ff - cc * ee) / den, 0.0), 1.0) if den > eps * aa * ee + 1e-30 else 0.0
            t = (bb * s + ff) / ee
            if t < 0.0:
                t = 0.0
                s = min(max(-cc / aa, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((bb - cc) / aa, 0.0), 1.0)
    x = rx + d1x * s - d2x * t
    y = ry + d1y * s - d2y * t
    z = rz + d1z * s - d2z * t
    return x * x + y * y + z * z


@njit(cache=True)
def _collides(q, arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw) -> bool:  # noqa: ANN001
    mdh, sc, sr, sf, sl, lbc, lbr, lbf, lstart, c0, c1, cr, cf, cstart = arm
    _sphere_world(q, mdh, sc, sf, rr, oo, pw)
    if _spheres_hit(pw, sr, sl, margin, tower):
        return True
    if _spheres_hit(pw, sr, sl, self_margin, static):
        return True
    # arm-arm pairs: link bounding spheres first
    for k in range(lbc.shape[0]):
        f = lbf[k]
        for r in range(3):
            lw[k, r] = rr[f, r, 0] * lbc[k, 0] + rr[f, r, 1] * lbc[k, 1] + rr[f, r, 2] * lbc[k, 2] + oo[f, r]
    cw0, cw1 = cw
    for i in range(c0.shape[0]):
        f = cf[i]
        for r in range(3):
            cw0[i, r] = rr[f, r, 0] * c0[i, 0] + rr[f, r, 1] * c0[i, 1] + rr[f, r, 2] * c0[i, 2] + oo[f, r]
            cw1[i, r] = rr[f, r, 0] * c1[i, 0] + rr[f, r, 1] * c1[i, 1] + rr[f, r, 2] * c1[i, 2] + oo[f, r]
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        dx = lw[a, 0] - lw[b, 0]
        dy = lw[a, 1] - lw[b, 1]
        dz = lw[a, 2] - lw[b, 2]
        lim = lbr[a] + lbr[b] + self_margin
        if dx * dx + dy * dy + dz * dz >= lim * lim:
            continue
        # exact capsule-capsule distances: the arm links are capsules, and spheres here would flag the
        # structural near-contacts (link2-link4, link3-link5 fold to ~1 cm) as false collisions
        for i in range(cstart[a], cstart[a + 1]):
            for j in range(cstart[b], cstart[b + 1]):
                lim = cr[i] + cr[j] + self_margin
                if _seg_dist2(cw0, cw1, i, j) < lim * lim:
                    return True
    return False


@njit(cache=True)
def _scratch(arm):  # noqa: ANN001, ANN202
    sc = arm[1]
    lbc = arm[5]
    nc = arm[9].shape[0]
    cw = (np.empty((nc, 3)), np.empty((nc, 3)))
    return np.empty((7, 3, 3)), np.empty((7, 3)), np.empty((sc.shape[0], 3)), np.empty((lbc.shape[0], 3)), cw


@njit(cache=True)
def _batch(qs, arm, tower, static, pairs, margin, self_margin):  # noqa: ANN001, ANN202
    rr, oo, pw, lw, cw = _scratch(arm)
    out = np.empty(qs.shape[0], dtype=np.bool_)
    for n in range(qs.shape[0]):
        out[n] = _collides(qs[n], arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw)
    return out


@njit(cache=True)
def _edge(qs, order, arm, tower, static, pairs, margin, self_margin):  # noqa: ANN001, ANN202
    """``(free, n_checked)`` over ``qs[order]`` with early exit at the first collision."""
    rr, oo, pw, lw, cw = _scratch(arm)
    for t in range(order.shape[0]):
        if _collides(qs[order[t]], arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw):
            return False, t + 1
    return True, order.shape[0]


@njit(cache=True)
def _min_dist_batch(qs, arm, tower, bound_r, cap):  # noqa: ANN001, ANN202
    """Lower bound of the arm–tower signed distance, capped at ``cap``, over all tower primitives."""
    mdh, sc, sr, sf = arm[0], arm[1], arm[2], arm[3]
    tk, trot, tctr, tpar = tower[0], tower[1], tower[2], tower[3]
    rr, oo, pw, lw, cw = _scratch(arm)
    out = np.empty(qs.shape[0])
    for n in range(qs.shape[0]):
        _sphere_world(qs[n], mdh, sc, sf, rr, oo, pw)
        best = cap
        for i in range(sc.shape[0]):
            for j in range(tk.shape[0]):
                dx = pw[i, 0] - tctr[j, 0]
                dy = pw[i, 1] - tctr[j, 1]
                dz = pw[i, 2] - tctr[j, 2]
                # bounding-sphere lower bound: skip primitives that cannot beat the current best
                if math.sqrt(dx * dx + dy * dy + dz * dz) - bound_r[j] - sr[i] >= best:
                    continue
                d = _sdf(j, tk, trot, tctr, tpar, pw[i, 0], pw[i, 1], pw[i, 2]) - sr[i]
                if d < best:
                    best = d
        out[n] = best
    return out


@njit(cache=True)
def _grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, fill, counts, items):  # noqa: ANN001
    """Count (``fill=False``) or write (``fill=True``) the primitives within ``rng`` of each cell centre."""
    h = 1.0 / gmeta[3]
    for j in range(kind.shape[0]):
        for ix in range(lo[j, 0], hi[j, 0]):
            cx = gmeta[0] + (ix + 0.5) * h
            for iy in range(lo[j, 1], hi[j, 1]):
                cy = gmeta[1] + (iy + 0.5) * h
                for iz in range(lo[j, 2], hi[j, 2]):
                    cz = gmeta[2] + (iz + 0.5) * h
                    if _sdf(j, kind, rot, ctr, par, cx, cy, cz) <= rng:
                        cell = (ix * gdims[1] + iy) * gdims[2] + iz
                        if fill:
                            items[counts[cell]] = j
                        counts[cell] += 1


# ------------------------------------------------------------------------------------------ data building
def _pack_tower(prims: list[tp.Primitive], base_inv: FloatArray) -> tuple[np.ndarray, ...]:
    """Kinds, rotations, centres, parameters (half extents / radius, half length) in the base frame."""
    n = len(prims)
    kind = np.zeros(n, np.int64)
    rot = np.zeros((n, 3, 3))
    ctr = np.zeros((n, 3))
    par = np.zeros((n, 3))
    for j, p in enumerate(prims):
        rot[j] = base_inv[:3, :3] @ p.rotation()
        ctr[j] = base_inv[:3, :3] @ np.asarray(p.center, float) + base_inv[:3, 3]
        if isinstance(p, tp.Box):
            par[j] = p.half_extents
        elif isinstance(p, tp.Cylinder):
            kind[j] = _CYL
            par[j] = (p.radius + CYLINDER_PAD, 0.5 * p.length + CYLINDER_PAD, 0.0)
        else:
            raise ConfigError(f"unsupported tower primitive {type(p).__name__}")
    return kind, rot, ctr, par


def _pack_robot_static(lead_screw: float) -> tuple[tuple[np.ndarray, ...], list[str]]:
    """Platform, upper gripper and base_link primitives in the base frame (they never move)."""
    base_in_platform = geo.base_pose(0.0)  # climb moves platform and base together: irrelevant here
    to_base = {
        "platform": np.linalg.inv(base_in_platform),
        "upper_gripper": np.linalg.inv(base_in_platform) @ _translation(0.0, 0.0, geo.UPPER_GRIPPER_Z + lead_screw),
        "base_link": np.eye(4),
    }
    kinds, rots, ctrs, pars, owner = [], [], [], [], []
    for name in rb.PLATFORM_LINKS:
        for prim in rb.LINK_GEOMETRY[name].primitives:
            t = to_base[name]
            if isinstance(prim, geo.Box):
                kinds.append(_BOX)
                rots.append(t[:3, :3] @ geo.rpy_matrix(prim.rpy))
                ctrs.append(t[:3, :3] @ np.asarray(prim.center, float) + t[:3, 3])
                pars.append(np.asarray(prim.half_extents, float))
            elif isinstance(prim, geo.Cylinder):
                p0, p1 = np.asarray(prim.p0, float), np.asarray(prim.p1, float)
                kinds.append(_CYL)
                rots.append(t[:3, :3] @ geo.rotation_z_to(p1 - p0))
                ctrs.append(t[:3, :3] @ ((p0 + p1) / 2.0) + t[:3, 3])
                pars.append(np.array([prim.radius + CYLINDER_PAD, 0.5 * np.linalg.norm(p1 - p0) + CYLINDER_PAD, 0.0]))
            else:  # a static capsule would need its own SDF; the platform has none
                raise ConfigError(f"unsupported static primitive {type(prim).__name__} on {name}")
            owner.append(name)
    packed = (np.array(kinds, np.int64), np.array(rots), np.array(ctrs), np.array(pars))
    return packed, owner


def _translation(x: float, y: float, z: float) -> FloatArray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _aabb(kind: np.ndarray, rot: np.ndarray, ctr: np.ndarray, par: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """World-axis bounding boxes of boxes and z-axis cylinders."""
    ext = np.einsum("nij,nj->ni", np.abs(rot), par)
    cyl = kind == _CYL
    if cyl.any():
        z = rot[cyl, :, 2]
        ext[cyl] = par[cyl, 0:1] * np.sqrt(np.clip(1.0 - z**2, 0.0, None)) + par[cyl, 1:2] * np.abs(z)
    return ctr - ext, ctr + ext


def _bound_radius(kind: np.ndarray, par: np.ndarray) -> FloatArray:
    """Radius of each primitive's bounding sphere about its centre."""
    box = np.linalg.norm(par, axis=1)
    cyl = np.hypot(par[:, 0], par[:, 1])
    return np.where(kind == _CYL, cyl, box)


def _build_grid(
    packed: tuple[np.ndarray, ...], lo_corner: FloatArray, n_cells: np.ndarray, cell: float, rng: float
) -> tuple[np.ndarray, ...]:
    kind, rot, ctr, par = packed
    gmeta = np.array([*lo_corner, 1.0 / cell])
    gdims = np.asarray(n_cells, np.int64)
    amin, amax = _aabb(kind, rot, ctr, par)
    lo = np.clip(np.floor((amin - rng - lo_corner) / cell), 0, gdims).astype(np.int64)
    hi = np.clip(np.floor((amax + rng - lo_corner) / cell) + 1, 0, gdims).astype(np.int64)
    ncell = int(np.prod(gdims))
    counts = np.zeros(ncell, np.int64)
    dummy = np.zeros(0, np.int64)
    _grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, False, counts, dummy)
    start = np.zeros(ncell + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    items = np.zeros(int(start[-1]), np.int64)
    fill = start[:-1].copy()
    _grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, True, fill, items)
    bits = np.packbits(counts > 0, bitorder="little")
    return gmeta, gdims, start, items, bits


# ------------------------------------------------------------------------------------------ the checker
class FastChecker:
    """Conservative sphere-cover collision checker built from a world's data (no PyBullet).

    Args:
        world: A :class:`towerbench.world.World` or :class:`SceneData`: primitives, base pose, margins.
        max_inflation: Largest amount a covering sphere exceeds its capsule (m); smaller = more spheres and
            fewer false collisions.
        cell: Broadphase grid cell edge (m).
        margin: Override of the world's arm–tower margin (m).
        self_margin: Override of the world's self-collision margin (m).
        lead_screw: Upper-gripper lift (m) the robot was loaded with.

    Attributes:
        n_checks: Configurations checked so far (edge checks count the configurations actually tested).
        spheres: The arm's :class:`ArmSpheres`.
    """

    def __init__(
        self,
        world: SceneLike,
        max_inflation: float = DEFAULT_MAX_INFLATION,
        cell: float = DEFAULT_CELL,
        margin: float | None = None,
        self_margin: float | None = None,
        lead_screw: float = LEAD_SCREW,
    ) -> None:
        if not cell > 0:
            raise ConfigError(f"cell must be positive, got {cell}")
        self.margin = float(world.margin if margin is None else margin)
        self.self_margin = float(world.self_margin if self_margin is None else self_margin)
        if not (self.margin >= 0 and self.self_margin >= 0):
            raise ConfigError("margins must be non-negative")
        self.base_pose = np.array(world.base_pose, float)
        self.spheres: ArmSpheres = arm_spheres(max_inflation)
        self.n_checks = 0
        sp = self.spheres
        mdh = MDH_ROWS
        n_links = len(sp.link_names)
        lstart = np.searchsorted(sp.link, np.arange(n_links + 1)).astype(np.int64)
        lbc = np.zeros((n_links, 3))
        lbr = np.zeros(n_links)
        lbf = np.zeros(n_links, np.int64)
        for k in range(n_links):
            c, r = sp.centers[lstart[k] : lstart[k + 1]], sp.radii[lstart[k] : lstart[k + 1]]
            lbc[k] = 0.5 * (c.min(axis=0) + c.max(axis=0))
            lbr[k] = float(np.max(np.linalg.norm(c - lbc[k], axis=1) + r)) + 1e-9
            lbf[k] = sp.frame[lstart[k]]
        caps = ARM_CAPSULES
        self._arm = (mdh, sp.centers, sp.radii, sp.frame, sp.link, lbc, lbr, lbf, lstart, *caps)
        r_max = float(sp.radii.max())
        half_diag = 0.5 * math.sqrt(3.0) * cell

        # workspace of the sphere centres: frame k's origin stays within reach[k] of the shoulder
        shoulder = np.array([0.0, 0.0, rb.MDH_D[0]])
        seg = np.hypot(rb.MDH_A, rb.MDH_D)
        reach = np.concatenate([[0.0, 0.0], np.cumsum(seg[1:])])  # index k: frame k (1..6)
        dist = reach[sp.frame] + np.linalg.norm(sp.centers, axis=1)
        half = float(dist.max()) + cell
        lo_corner = shoulder - half
        n_cells = np.full(3, math.ceil(2.0 * half / cell), np.int64)

        base_inv = np.linalg.inv(self.base_pose)
        tower = _pack_tower(list(world.primitives), base_inv)
        self.n_primitives = len(world.primitives)
        grid = _build_grid(tower, lo_corner, n_cells, cell, half_diag + r_max + self.margin)
        allow_t = np.ones((1, self.n_primitives), np.bool_)
        self._tower = (*tower, *grid, allow_t)
        self._tower_bound = _bound_radius(tower[0], tower[3])

        static, owner = _pack_robot_static(lead_screw)
        pairs = set(map(frozenset, rb.SELF_COLLISION_PAIRS))
        allow_s = np.array([[frozenset((ln, o)) in pairs for o in owner] for ln in sp.link_names], np.bool_)
        sgrid = _build_grid(static, lo_corner, n_cells, cell, half_diag + r_max + self.self_margin)
        self._static = (*static, *sgrid, allow_s)
        arm_pairs = [
            (sp.link_names.index(a), sp.link_names.index(b))
            for a, b in rb.SELF_COLLISION_PAIRS
            if a in LINK_FRAME and b in LINK_FRAME
        ]
        self._pairs = np.array(arm_pairs, np.int64).reshape(-1, 2)
        self.grid_cells = int(np.prod(n_cells))
        self.grid_entries = int(grid[2][-1])

    # -------------------------------------------------------------------- queries
    def _args(self) -> tuple[Any, ...]:
        return self._arm, self._tower, self._static, self._pairs, self.margin, self.self_margin

    def in_collision_batch(self, qs: FloatArray) -> BoolArray:
        """Whether each row of ``qs`` (n, 6) is in collision (conservative: never a false free)."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        if qs.shape[-1] != 6:
            raise ConfigError(f"configurations must have 6 joints, got shape {qs.shape}")
        self.n_checks += len(qs)
        return _batch(qs, *self._args())

    def in_collision(self, q: FloatArray) -> bool:
        """Whether configuration ``q`` (6,) is in collision."""
        return bool(self.in_collision_batch(np.asarray(q, float).reshape(1, 6))[0])

    def edge_free(self, qs: FloatArray) -> bool:
        """Whether every configuration of an edge (rows of ``qs``) is free; stops at the first collision.

        Configurations are tested ends first, then by bisection (:func:`towerbench.collision.order.bisection_order`).
        """
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        free, n = _edge(qs, bisection_order(len(qs)), *self._args())
        self.n_checks += int(n)
        return bool(free)

    def min_distance_batch(self, qs: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """Lower bound of the arm–tower distance (m) per row of ``qs``, capped at ``max_distance``.

        Where the arm is clear of the tower the value is a lower bound of the true distance (the spheres
        contain the arm); where the arm penetrates a primitive it is ``<= 0`` but not a bound of the
        penetration depth (a union's depth exceeds its parts'). Checks every tower primitive (with
        bounding-sphere pruning), so it is slower than a collision
        check; it ignores self-collision, like :meth:`towerbench.world.World.clearance`.
        """
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        return _min_dist_batch(qs, self._arm, self._tower, self._tower_bound, float(max_distance))

    def sphere_centers(self, q: FloatArray) -> FloatArray:
        """World-frame sphere centres at ``q`` from the compiled FK, shape ``(m, 3)``."""
        q = np.ascontiguousarray(np.asarray(q, float).reshape(6))
        rr, oo = np.empty((7, 3, 3)), np.empty((7, 3))
        pw = np.empty((len(self.spheres.radii), 3))
        _sphere_world_py(q, self._arm[0], self._arm[1], self._arm[3], rr, oo, pw)
        return pw @ self.base_pose[:3, :3].T + self.base_pose[:3, 3]

    def __repr__(self) -> str:
        return (
            f"FastChecker({len(self.spheres.radii)} spheres, {self.n_primitives} primitives, "
            f"margin={self.margin}, self_margin={self.self_margin})"
        )
