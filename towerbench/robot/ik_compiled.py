"""Compiled (numba) single-branch analytic IK: the same formulas as :func:`kinematics.ik`, per point.

The numpy version evaluates all branches with array overhead per call (~0.3 ms); task-space motion
checks call IK on small batches thousands of times per plan, so this loop version (a few µs per call)
is what :class:`towerbench.problem.PlanningProblem` uses. Tests check it agrees with the numpy IK.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.fk_compiled import MDH_ROWS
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
from towerbench.robot.sweep import ARM_CAPSULES, sample_geometry_into, segment_sweep
from towerbench.types import BoolArray, FloatArray

_SING_EPS = 1e-12
#: A task edge whose refinement needs more than ``max(MAX_SAMPLES_MIN, MAX_SAMPLES_FACTOR · coarse
#: samples)`` samples is rejected (status 3): at 2.5 mm per step that is metres of arm sweep.
MAX_SAMPLES_MIN = 4096
MAX_SAMPLES_FACTOR = 16
#: Most parts one step of a task edge is split into per refinement round.
MAX_SPLIT = 64
_TWO_PI = 2.0 * math.pi


def subdivide(t: np.ndarray, k: np.ndarray, n_coarse: int) -> np.ndarray | None:
    """One refinement round of the numpy references: step ``i`` of the parameters ``t`` split into ``k[i]``.

    Returns:
        The refined parameters, or None where IK jumps (a step that needs splitting is already shorter than
        1e-7: a branch discontinuity) or the edge would need more than the sample cap.
    """
    dt = np.diff(t)
    if (dt[k > 1] < 1e-7).any():
        return None
    k = np.clip(k, 1, MAX_SPLIT)
    if k.sum() + 1 > max(MAX_SAMPLES_MIN, MAX_SAMPLES_FACTOR * n_coarse):
        return None
    seg = np.repeat(np.arange(len(k)), k)
    frac = (np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    return np.append(t[seg] + frac * dt[seg], 1.0)


_CONSTS = (
    np.ascontiguousarray(MDH_ALPHA, dtype=np.float64),
    np.ascontiguousarray(MDH_OFFSET, dtype=np.float64),
    np.ascontiguousarray(JOINT_LOWER, dtype=np.float64),
    np.ascontiguousarray(JOINT_UPPER, dtype=np.float64),
    float(UPPER_ARM),
    float(FOREARM),
    float(SHOULDER_HEIGHT),
    float(WRIST_TO_FLANGE + TOOL_LENGTH),
)


@njit(cache=True)
def _wrap(a: float) -> float:
    return math.pi - np.mod(math.pi - a, _TWO_PI)


@njit(cache=True)
def _ik_point(
    r06: np.ndarray,
    px: float,
    py: float,
    pz: float,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
    r03: np.ndarray,
    r36: np.ndarray,
    out: np.ndarray,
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
    poses: np.ndarray,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
) -> tuple[np.ndarray, np.ndarray]:
    n = poses.shape[0]
    out = np.empty((n, 6))
    ok = np.zeros(n, dtype=np.bool_)
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    for i in range(n):
        ok[i] = _ik_point(
            poses[i, :3, :3],
            poses[i, 0, 3],
            poses[i, 1, 3],
            poses[i, 2, 3],
            branch,
            alpha,
            offset,
            lower,
            upper,
            l2,
            l3,
            sh_h,
            wrist,
            r03,
            r36,
            out[i],
        )
    return out, ok


@njit(cache=True, inline="always")
def _ik_on_segment(
    t: float,
    a: np.ndarray,
    d: np.ndarray,
    rot: np.ndarray,
    base_r: np.ndarray,
    base_t: np.ndarray,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
    r03: np.ndarray,
    r36: np.ndarray,
    out: np.ndarray,
) -> bool:
    """IK of the tool-tip point ``a + t d`` (world frame) into ``out``; False when it has none."""
    wx = a[0] + t * d[0] - base_t[0]
    wy = a[1] + t * d[1] - base_t[1]
    wz = a[2] + t * d[2] - base_t[2]
    # base-frame position: base_rᵀ (p - base_t)
    px = base_r[0, 0] * wx + base_r[1, 0] * wy + base_r[2, 0] * wz
    py = base_r[0, 1] * wx + base_r[1, 1] * wy + base_r[2, 1] * wz
    pz = base_r[0, 2] * wx + base_r[1, 2] * wy + base_r[2, 2] * wz
    return _ik_point(rot, px, py, pz, branch, alpha, offset, lower, upper, l2, l3, sh_h, wrist, r03, r36, out)


@njit(cache=True)
def _ik_world(
    x: np.ndarray,
    rot: np.ndarray,
    base_r: np.ndarray,
    base_t: np.ndarray,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
) -> tuple[np.ndarray, bool]:
    q = np.empty(6)
    ok = _ik_on_segment(
        0.0,
        x,
        x,
        rot,
        base_r,
        base_t,
        branch,
        alpha,
        offset,
        lower,
        upper,
        l2,
        l3,
        sh_h,
        wrist,
        np.empty((3, 3)),
        np.empty((3, 3)),
        q,
    )
    return q, ok


@njit(cache=True)
def _task_edge_coarse(
    a: np.ndarray,
    b: np.ndarray,
    step: float,
    rot: np.ndarray,
    base_r: np.ndarray,
    base_t: np.ndarray,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """IK at ``t = 0, 1/n, …, 1`` along the tool-tip segment a→b, one sample per ``step`` of tool travel:
    ``(t, q, status)`` with status 0 ok, 1 IK failure (then empty)."""
    d = b - a
    m = max(1, int(math.ceil(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / step))) + 1
    t = np.linspace(0.0, 1.0, m)
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    qs = np.empty((m, 6))
    for i in range(m):
        if not _ik_on_segment(
            t[i], a, d, rot, base_r, base_t, branch, alpha, offset, lower, upper, l2, l3, sh_h, wrist, r03, r36, qs[i]
        ):
            return t[:0], qs[:0], 1
    return t, qs, 0


@njit(cache=True)
def _task_edge_refine(
    a: np.ndarray,
    b: np.ndarray,
    t: np.ndarray,
    qs: np.ndarray,
    max_sweep: float,
    radii: np.ndarray,
    max_rounds: int,
    mdh: np.ndarray,
    cp0: np.ndarray,
    cp1: np.ndarray,
    crad: np.ndarray,
    cframe: np.ndarray,
    rot: np.ndarray,
    base_r: np.ndarray,
    base_t: np.ndarray,
    branch: int,
    alpha: np.ndarray,
    offset: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    l2: float,
    l3: float,
    sh_h: float,
    wrist: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Refine the samples ``(t, qs)`` of the segment a→b until no arm point moves more than ``max_sweep``
    per step (the chord + curvature bound of :func:`towerbench.robot.sweep.segment_sweep`); only new
    samples are solved in each round. Returns ``(qs, new, status)``: ``new`` marks the samples not in the
    input; status 0 ok, 1 IK failure, 2 IK discontinuity, 3 no convergence (then empty)."""
    d = b - a
    m = t.shape[0]
    n_input = m  # the input (coarse) samples: the sample cap is relative to them
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    oo = np.empty((7, 3))
    nc = crad.shape[0]
    ends = np.empty((m, nc, 2, 3))
    rots = np.empty((m, 7, 3, 3))
    new = np.zeros(m, dtype=np.bool_)
    empty = np.empty((0, 6))
    none = np.zeros(0, dtype=np.bool_)
    for i in range(m):
        sample_geometry_into(qs[i], mdh, cp0, cp1, cframe, rots[i], oo, ends[i])
    for _ in range(max_rounds):
        ks = np.empty(m - 1, dtype=np.int64)
        total = 1
        done = True
        for i in range(m - 1):
            sweep = segment_sweep(qs[i], qs[i + 1], ends[i], ends[i + 1], rots[i], rots[i + 1], crad, cframe, radii)
            k = int(math.ceil(sweep / max_sweep))
            if k > 1:
                done = False
                if t[i + 1] - t[i] < 1e-7:  # IK jumps (a wrap at a joint limit, a branch flip)
                    return empty, none, 2
            # at most MAX_SPLIT parts per round: a jump asks for thousands of samples per round, a capped
            # split finds it by the spacing test above within a few rounds
            ks[i] = min(max(k, 1), MAX_SPLIT)
            total += ks[i]
        if done:
            return qs, new, 0
        if total > max(MAX_SAMPLES_MIN, MAX_SAMPLES_FACTOR * n_input):
            # the arm would sweep metres for centimetres of tool travel: an IK jump (branch flip) or a
            # near-singular stretch no real arm tracks; refining further costs milliseconds per edge
            return empty, none, 3
        nt = np.empty(total)
        nq = np.empty((total, 6))
        nends = np.empty((total, nc, 2, 3))
        nrots = np.empty((total, 7, 3, 3))
        nnew = np.ones(total, dtype=np.bool_)
        c = 0
        for i in range(m):
            nt[c] = t[i]
            nq[c] = qs[i]
            nends[c] = ends[i]
            nrots[c] = rots[i]
            nnew[c] = new[i]
            c += 1
            if i == m - 1:
                break
            for j in range(1, ks[i]):
                nt[c] = t[i] + (t[i + 1] - t[i]) * j / ks[i]
                if not _ik_on_segment(
                    nt[c],
                    a,
                    d,
                    rot,
                    base_r,
                    base_t,
                    branch,
                    alpha,
                    offset,
                    lower,
                    upper,
                    l2,
                    l3,
                    sh_h,
                    wrist,
                    r03,
                    r36,
                    nq[c],
                ):
                    return empty, none, 1
                sample_geometry_into(nq[c], mdh, cp0, cp1, cframe, nrots[c], oo, nends[c])
                c += 1
        t, qs, ends, rots, new, m = nt, nq, nends, nrots, nnew, total
    return empty, none, 3


class TaskEdge:
    """Compiled task-space edges of one query: joint samples along straight tool-tip segments.

    The tool keeps the query's orientation and the arm the query's IK branch. Consecutive samples move no
    arm point more than ``max_sweep`` (the chord + curvature bound of :mod:`towerbench.robot.sweep`); the
    numpy reference is :meth:`towerbench.problem.PlanningProblem.edge_joints_reference`.

    Args:
        tool_rot_base: Tool orientation in the arm's base frame (3, 3).
        base_pose: Arm base pose in the world (4, 4).
        branch: IK branch (0..7).
        radii: Global sweep radii (:func:`towerbench.robot.sweep.joint_sweep_radii`).
        max_rounds: Refinement rounds before giving up (status 3).
    """

    def __init__(
        self, tool_rot_base: FloatArray, base_pose: FloatArray, branch: int, radii: FloatArray, max_rounds: int = 8
    ) -> None:
        if not 0 <= branch < 8:
            raise ValueError(f"branch must be in 0..7, got {branch}")
        pose = np.asarray(base_pose, dtype=np.float64)
        self._ik_args = (
            np.ascontiguousarray(tool_rot_base, dtype=np.float64),
            np.ascontiguousarray(pose[:3, :3]),
            np.ascontiguousarray(pose[:3, 3]),
            int(branch),
            *_CONSTS,
        )
        self._sweep_args = (np.ascontiguousarray(radii, dtype=np.float64), int(max_rounds), MDH_ROWS, *ARM_CAPSULES[:4])

    def ik(self, x: FloatArray) -> FloatArray | None:
        """Joints placing the tool tip at world point ``x`` (3,), or None outside reach or the joint limits."""
        q, ok = _ik_world(_vec3(x), *self._ik_args)
        return q if ok else None

    def coarse(self, a: FloatArray, b: FloatArray, step: float) -> tuple[FloatArray, FloatArray, int]:
        """``(t, q, status)``: IK samples one ``step`` of tool travel apart (status 0 ok, 1 IK failure)."""
        return _task_edge_coarse(_vec3(a), _vec3(b), float(step), *self._ik_args)

    def refine(
        self, a: FloatArray, b: FloatArray, t: FloatArray, qs: FloatArray, max_sweep: float
    ) -> tuple[FloatArray, BoolArray, int]:
        """``(q, new, status)``: :func:`_task_edge_refine` of the samples ``(t, qs)`` of :meth:`coarse`."""
        return _task_edge_refine(_vec3(a), _vec3(b), t, qs, float(max_sweep), *self._sweep_args, *self._ik_args)

    def joints(self, a: FloatArray, b: FloatArray, max_sweep: float) -> tuple[FloatArray, int]:
        """``(q, status)``: the refined samples of segment a→b (status as :func:`_task_edge_refine`)."""
        a, b = _vec3(a), _vec3(b)
        t, qs, status = _task_edge_coarse(a, b, float(max_sweep), *self._ik_args)
        if status != 0:
            return qs, status
        qs, _, status = _task_edge_refine(a, b, t, qs, float(max_sweep), *self._sweep_args, *self._ik_args)
        return qs, status


def _vec3(x: FloatArray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def ik_branch_compiled(poses: FloatArray, branch: int) -> tuple[FloatArray, BoolArray]:
    """Analytic IK of ``(n, 4, 4)`` TCP poses (base frame) on one branch: ``(q (n, 6), ok (n,))``.

    Unreachable rows are NaN; ``ok`` is False outside the joint limits.
    """
    if not 0 <= branch < 8:
        raise ValueError(f"branch must be in 0..7, got {branch}")
    poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4))
    return _ik_loop(poses, int(branch), *_CONSTS)
