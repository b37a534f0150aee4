"""Numba kernels of the fast collision checker (:class:`towerbench.collision.fast.FastChecker`).

The data layouts they take are packed by :mod:`towerbench.collision.fast`: the arm (MDH rows, covering
spheres, link bounding spheres, capsules), the tower and the static robot parts (primitive kinds,
rotations, centres, parameters in the arm's base frame, plus their broadphase grid) and the arm–arm pairs.
Every kernel is ``cache=True`` without fastmath; :func:`towerbench.kernels.warm_up` compiles them all.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.fk_compiled import fk_into


@njit(cache=True, inline="always")
def _sdf(
    j: int, kind: np.ndarray, rot: np.ndarray, ctr: np.ndarray, par: np.ndarray, px: float, py: float, pz: float
) -> float:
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
def sphere_world_py(q, mdh, sc, sf, rr, oo, out) -> None:  # noqa: ANN001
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
def collides_batch(qs, arm, tower, static, pairs, margin, self_margin):  # noqa: ANN001, ANN202
    rr, oo, pw, lw, cw = _scratch(arm)
    out = np.empty(qs.shape[0], dtype=np.bool_)
    for n in range(qs.shape[0]):
        out[n] = _collides(qs[n], arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw)
    return out


@njit(cache=True)
def edge_check(qs, order, arm, tower, static, pairs, margin, self_margin):  # noqa: ANN001, ANN202
    """``(free, n_checked)`` over ``qs[order]`` with early exit at the first collision."""
    rr, oo, pw, lw, cw = _scratch(arm)
    for t in range(order.shape[0]):
        if _collides(qs[order[t]], arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw):
            return False, t + 1
    return True, order.shape[0]


@njit(cache=True)
def min_distance_batch(qs, arm, tower, bound_r, cap):  # noqa: ANN001, ANN202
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
def grid_fill(kind, rot, ctr, par, lo, hi, gmeta, gdims, rng, fill, counts, items):  # noqa: ANN001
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
