"""Compiled (numba) forward kinematics and manipulability of the MDH arm, for the planners' hot loops.

The numpy versions in :mod:`towerbench.robot.kinematics` are vectorized over batches but cost tens of µs
per single configuration; planners evaluate single configurations thousands of times per query. Tests
check both agree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.mdh import MDH_A, MDH_ALPHA, MDH_D, MDH_OFFSET, TOOL_LENGTH
from towerbench.types import FloatArray

#: MDH table rows ``cos α, sin α, a, d, offset`` as the compiled kernels take it.
MDH_ROWS = np.ascontiguousarray(
    np.stack([np.cos(MDH_ALPHA), np.sin(MDH_ALPHA), MDH_A, MDH_D, MDH_OFFSET]), dtype=np.float64
)


@njit(cache=True, inline="always")
def fk_into(q: np.ndarray, mdh: np.ndarray, rr: np.ndarray, oo: np.ndarray) -> None:
    """MDH frames 0..6 (rotation ``rr[i]``, origin ``oo[i]``) in the base frame; ``mdh`` is :data:`MDH_ROWS`."""
    for i in range(3):
        for k in range(3):
            rr[0, i, k] = 1.0 if i == k else 0.0
        oo[0, i] = 0.0
    for i in range(6):
        th = q[i] + mdh[4, i]
        ct = math.cos(th)
        st = math.sin(th)
        ca = mdh[0, i]
        sa = mdh[1, i]
        a = mdh[2, i]
        d = mdh[3, i]
        # T = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)
        t00, t01, t02, t03 = ct, -st, 0.0, a
        t10, t11, t12, t13 = st * ca, ct * ca, -sa, -sa * d
        t20, t21, t22, t23 = st * sa, ct * sa, ca, ca * d
        for r in range(3):
            p0 = rr[i, r, 0]
            p1 = rr[i, r, 1]
            p2 = rr[i, r, 2]
            rr[i + 1, r, 0] = p0 * t00 + p1 * t10 + p2 * t20
            rr[i + 1, r, 1] = p0 * t01 + p1 * t11 + p2 * t21
            rr[i + 1, r, 2] = p0 * t02 + p1 * t12 + p2 * t22
            oo[i + 1, r] = p0 * t03 + p1 * t13 + p2 * t23 + oo[i, r]


@njit(cache=True)
def _manipulability(q: np.ndarray, mdh: np.ndarray, tool: float) -> float:
    """``|det J|`` of the TCP's geometric Jacobian (LU with partial pivoting on the 6×6 matrix)."""
    rr = np.empty((7, 3, 3))
    oo = np.empty((7, 3))
    fk_into(q, mdh, rr, oo)
    p = np.empty(3)
    for r in range(3):
        p[r] = oo[6, r] + tool * rr[6, r, 2]
    j = np.empty((6, 6))
    for i in range(6):
        zx, zy, zz = rr[i + 1, 0, 2], rr[i + 1, 1, 2], rr[i + 1, 2, 2]
        vx, vy, vz = p[0] - oo[i + 1, 0], p[1] - oo[i + 1, 1], p[2] - oo[i + 1, 2]
        j[0, i] = zy * vz - zz * vy
        j[1, i] = zz * vx - zx * vz
        j[2, i] = zx * vy - zy * vx
        j[3, i] = zx
        j[4, i] = zy
        j[5, i] = zz
    det = 1.0
    for c in range(6):
        piv = c
        for r in range(c + 1, 6):
            if abs(j[r, c]) > abs(j[piv, c]):
                piv = r
        if j[piv, c] == 0.0:
            return 0.0
        if piv != c:
            for k in range(6):
                j[c, k], j[piv, k] = j[piv, k], j[c, k]
        det *= j[c, c]
        for r in range(c + 1, 6):
            f = j[r, c] / j[c, c]
            for k in range(c, 6):
                j[r, k] -= f * j[c, k]
    return abs(det)


def manipulability_compiled(q: FloatArray) -> float:
    """Yoshikawa manipulability ``|det J|`` of one configuration (same value as
    :func:`towerbench.robot.kinematics.manipulability`)."""
    return float(_manipulability(np.ascontiguousarray(q, dtype=np.float64), MDH_ROWS, float(TOOL_LENGTH)))
