"""Compiled (numba) single-branch analytic IK: the same formulas as :func:`kinematics.ik`, per point.

The numpy version evaluates all branches with array overhead per call (~0.3 ms); task-space motion
checks call IK on small batches thousands of times per plan, so this loop version (a few µs per call)
is what :class:`towerbench.problem.PlanningProblem` uses. Tests check it agrees with the numpy IK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.mdh import (
    FOREARM,
    JOINT_LOWER,
    JOINT_UPPER,
    MDH_ALPHA,
    MDH_OFFSET,
    SHOULDER_HEIGHT,
    TOOL_LENGTH,
    UPPER_ARM,
    WRIST_TO_FLANGE,
)
from towerbench.types import BoolArray, FloatArray

_SING_EPS = 1e-12
_TWO_PI = 2.0 * math.pi
_CONSTS = (
    np.ascontiguousarray(MDH_ALPHA, dtype=np.float64), np.ascontiguousarray(MDH_OFFSET, dtype=np.float64),
    np.ascontiguousarray(JOINT_LOWER, dtype=np.float64), np.ascontiguousarray(JOINT_UPPER, dtype=np.float64),
    float(UPPER_ARM), float(FOREARM), float(SHOULDER_HEIGHT), float(WRIST_TO_FLANGE + TOOL_LENGTH),
)


@njit(cache=True)
def _wrap(a: float) -> float:
    return math.pi - np.mod(math.pi - a, _TWO_PI)


@njit(cache=True)
def _ik_point(
    r06: np.ndarray, px: float, py: float, pz: float, branch: int, alpha: np.ndarray, offset: np.ndarray,
    lower: np.ndarray, upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float,
    r03: np.ndarray, r36: np.ndarray, out: np.ndarray,
) -> bool:
    """IK of one TCP pose (rotation ``r06``, position ``p``) into ``out``; False if unreachable or outside
    the limits (``out`` is NaN when unreachable). ``r03``/``r36`` are 3×3 work arrays."""
    b_sh = (branch & 1) != 0
    b_el = (branch & 2) != 0
    b_wr = (branch & 4) != 0
    xw = px - wrist * r06[0, 2]
    yw = py - wrist * r06[1, 2]
    zw = pz - wrist * r06[2, 2]
    rho = math.hypot(xw, yw)
    az = math.atan2(yw, xw) if rho > _SING_EPS else 0.0
    q1 = az + (math.pi if b_sh else 0.0)
    xp = -rho if b_sh else rho
    hp = zw - sh_h
    dd = (xp * xp + hp * hp - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
    if abs(dd) > 1.0 + 1e-12:
        out[:] = np.nan
        return False
    dd = min(1.0, max(-1.0, dd))
    q3 = math.acos(dd) * (-1.0 if b_el else 1.0)
    px2 = l2 + l3 * math.cos(q3)
    py2 = l3 * math.sin(q3)
    q2 = math.atan2(hp, xp) - math.atan2(py2, px2) - offset[1]
    # R03 = Π RotX(α) RotZ(θ + offset), multiplied in place (no temporaries: this loop is hot)
    r03[:, :] = 0.0
    r03[0, 0] = r03[1, 1] = r03[2, 2] = 1.0
    th = (q1 + offset[0], q2 + offset[1], q3 + offset[2])
    for j in range(3):
        ct, st = math.cos(th[j]), math.sin(th[j])
        ca, sa = math.cos(alpha[j]), math.sin(alpha[j])
        for r in range(3):
            m0, m1, m2 = r03[r, 0], r03[r, 1], r03[r, 2]
            r03[r, 0] = m0 * ct + m1 * ca * st + m2 * sa * st
            r03[r, 1] = -m0 * st + m1 * ca * ct + m2 * sa * ct
            r03[r, 2] = -m1 * sa + m2 * ca
    for r in range(3):
        for c in range(3):
            r36[r, c] = r03[0, r] * r06[0, c] + r03[1, r] * r06[1, c] + r03[2, r] * r06[2, c]
    sgn = -1.0 if b_wr else 1.0
    s5 = sgn * math.hypot(r36[0, 2], r36[2, 2])
    c5 = -r36[1, 2]
    q5 = math.atan2(s5, c5)
    if abs(s5) > 1e-9:
        q4 = math.atan2(sgn * r36[2, 2], sgn * r36[0, 2])
        q6 = math.atan2(-sgn * r36[1, 1], sgn * r36[1, 0])
    else:
        q4 = 0.0
        cs = (1.0 if c5 > 0 else -1.0) if c5 != 0 else 1.0
        q6 = math.atan2(-cs * r36[0, 1], cs * r36[0, 0])
    q = (q1, q2, q3, q4, q5, q6)
    good = True
    for j in range(6):
        v = _wrap(q[j])
        if v < lower[j] or v > upper[j]:
            for k in (1.0, -1.0):
                w = v + k * _TWO_PI
                if (v < lower[j] or v > upper[j]) and lower[j] <= w <= upper[j]:
                    v = w
        out[j] = v
        if not (lower[j] - 1e-12 <= v <= upper[j] + 1e-12):
            good = False
    return good


@njit(cache=True)
def _ik_loop(
    poses: np.ndarray, branch: int, alpha: np.ndarray, offset: np.ndarray, lower: np.ndarray,
    upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float,
) -> tuple[np.ndarray, np.ndarray]:
    n = poses.shape[0]
    out = np.empty((n, 6))
    ok = np.zeros(n, dtype=np.bool_)
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    for i in range(n):
        ok[i] = _ik_point(poses[i, :3, :3], poses[i, 0, 3], poses[i, 1, 3], poses[i, 2, 3], branch, alpha,
                          offset, lower, upper, l2, l3, sh_h, wrist, r03, r36, out[i])
    return out, ok


@njit(cache=True)
def _task_edge(
    a: np.ndarray, b: np.ndarray, rot: np.ndarray, base_r: np.ndarray, base_t: np.ndarray, branch: int,
    max_sweep: float, radii: np.ndarray, max_rounds: int, alpha: np.ndarray, offset: np.ndarray,
    lower: np.ndarray, upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float,
) -> tuple[np.ndarray, int]:
    """Joint configurations along the straight tool-tip segment a→b (world frame), refined until no arm
    point moves more than ``max_sweep`` per step (bound Σ r_i |Δq_i|). Status: 0 ok, 1 IK failure,
    2 IK discontinuity, 3 no convergence (the configurations are then empty)."""
    d = b - a
    n = max(1, int(math.ceil(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / max_sweep)))
    t = np.linspace(0.0, 1.0, n + 1)
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    empty = np.empty((0, 6))
    for _ in range(max_rounds):
        m = t.shape[0]
        qs = np.empty((m, 6))
        for i in range(m):
            wx = a[0] + t[i] * d[0] - base_t[0]
            wy = a[1] + t[i] * d[1] - base_t[1]
            wz = a[2] + t[i] * d[2] - base_t[2]
            # base-frame position: base_rᵀ (p - base_t)
            px = base_r[0, 0] * wx + base_r[1, 0] * wy + base_r[2, 0] * wz
            py = base_r[0, 1] * wx + base_r[1, 1] * wy + base_r[2, 1] * wz
            pz = base_r[0, 2] * wx + base_r[1, 2] * wy + base_r[2, 2] * wz
            if not _ik_point(rot, px, py, pz, branch, alpha, offset, lower, upper, l2, l3, sh_h, wrist,
                             r03, r36, qs[i]):
                return empty, 1
        ks = np.empty(m - 1, dtype=np.int64)
        total = 1
        done = True
        for i in range(m - 1):
            s = 0.0
            for j in range(6):
                s += radii[j] * abs(qs[i + 1, j] - qs[i, j])
            k = int(math.ceil(s / max_sweep))
            if k > 1:
                done = False
                if t[i + 1] - t[i] < 1e-7:
                    return empty, 2
            ks[i] = max(k, 1)
            total += ks[i]
        if done:
            return qs, 0
        nt = np.empty(total)
        c = 0
        for i in range(m - 1):
            for j in range(ks[i]):
                nt[c] = t[i] + (t[i + 1] - t[i]) * j / ks[i]
                c += 1
        nt[c] = 1.0
        t = nt
    return empty, 3


def task_edge_compiled(
    a: FloatArray, b: FloatArray, tool_rot_base: FloatArray, base_pose: FloatArray, branch: int,
    max_sweep: float, radii: FloatArray, max_rounds: int = 6,
) -> tuple[FloatArray, int]:
    """Compiled task-space edge: see :func:`_task_edge` (the same refinement as the numpy reference,
    :meth:`towerbench.problem.PlanningProblem.edge_joints_reference`)."""
    return _task_edge(
        np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64),
        np.ascontiguousarray(tool_rot_base, dtype=np.float64), np.ascontiguousarray(base_pose[:3, :3]),
        np.ascontiguousarray(base_pose[:3, 3]), int(branch), float(max_sweep),
        np.ascontiguousarray(radii, dtype=np.float64), int(max_rounds), *_CONSTS,
    )


def ik_branch_compiled(poses: FloatArray, branch: int) -> tuple[FloatArray, BoolArray]:
    """Analytic IK of ``(n, 4, 4)`` TCP poses (base frame) on one branch: ``(q (n, 6), ok (n,))``.

    Unreachable rows are NaN; ``ok`` is False outside the joint limits.
    """
    if not 0 <= branch < 8:
        raise ValueError(f"branch must be in 0..7, got {branch}")
    poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4))
    return _ik_loop(poses, int(branch), *_CONSTS)
