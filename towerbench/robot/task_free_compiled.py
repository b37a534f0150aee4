"""Kinematics of the ``task_free`` space: tool-tip position plus a tilt of the tool axis within a cone.

A ``task_free`` state is ``x = (p, u, v)``: the tool-tip position ``p`` (world frame, m) and ``(u, v) = L · (a, b)``,
where ``ω = (a, b, 0)`` is a rotation vector in the query's tool frame, perpendicular to the tool axis ``z``: the
tool orientation of the state is ``R = R_query · Rot(ω)``, the query's orientation tilted about the tool tip by the
angle ``|ω|`` about the in-plane axis ``ω / |ω|``. The tool axis stays within the cone of half-angle
:data:`CONE_HALF_ANGLE` around the query's tool axis: the bounds are the box ``|a|, |b| <= CONE_HALF_ANGLE`` and
:func:`in_cone` makes the states outside the round cone invalid. Rotation *about* the tool axis stays fixed (the
query's): the tool axis is joint 6's axis, so that rotation is joint 6 alone and moves no collision geometry
and no singularity distance (the finding of the previous ψ version of this space).

:data:`TILT_LENGTH` ``L`` is the lever of the tilt, the tool tip to wrist-centre distance ``d6 + TOOL_LENGTH``
(0.2525 m): a tilt by ``θ`` about the tool tip moves the wrist centre by ``2 L sin(θ/2) ≈ L θ``. Storing ``L · ω``
makes the space Euclidean in metres, so every planner's own metric is the space's metric
``sqrt(|Δp|² + L² |Δω|²)`` (``|Δω|`` measures the tilt change to first order), without any planner knowing
about the tilt.

IK: the analytic IK of :mod:`towerbench.robot.ik_compiled` of the pose ``(p, R)`` on the query's branch. It
returns joints 4 and 6 wrapped to ``(−π, π]``, so a continuous motion through ±π would show as a false 2π jump.
Along an edge every sample's joints 4 and 6 are therefore *unwrapped* to the 2π-equivalent value nearest the
previous sample's (:func:`_unwrap_to`; each refinement round re-unwraps the samples in order, so the result is the
sequential unwrap on the final grid), and the limits are checked on the unwrapped values (joint 4 spans ±π, so
going through ±π is a limit violation; joint 6 spans ±2π). A real branch jump (θ5 through 0 on the fixed wrist
branch: joints 4 and 6 jump by π) is not a multiple of 2π, stays a jump and is refused by the refinement
(status 2), as in ``task``. A single state (:meth:`TaskFreeEdge.ik`) gets the wrapped IK; an edge that continues
a path starts from the path's previous configuration (``q0``), so a path's dense joints are continuous across
its waypoints.

Edges (:class:`TaskFreeEdge`): the tool tip moves on the straight segment and ``(u, v)`` linearly with it;
samples one ``step`` of 5-D length apart are refined until the chord + curvature bound of
:func:`towerbench.robot.sweep.segment_sweep` moves no arm point more than ``max_sweep`` per step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.fk_compiled import MDH_ROWS
from towerbench.robot.ik_compiled import _CONSTS, MAX_SAMPLES_FACTOR, MAX_SAMPLES_MIN, MAX_SPLIT, _ik_point, subdivide
from towerbench.robot.mdh import TOOL_LENGTH, WRIST_TO_FLANGE
from towerbench.robot.sweep import ARM_CAPSULES, edge_sweeps, sample_geometry_into, segment_sweep
from towerbench.types import BoolArray, FloatArray

__all__ = ["CONE_HALF_ANGLE", "TILT_LENGTH", "TaskFreeEdge", "in_cone", "tilted_rotation"]

#: Half-angle (rad) of the cone the tool axis may tilt in around the query's tool axis (20°).
CONE_HALF_ANGLE = math.radians(20.0)
#: Lever of the tilt (m/rad): tool tip to wrist centre. The state's last two coordinates are ``L · (a, b)``.
TILT_LENGTH = float(WRIST_TO_FLANGE + TOOL_LENGTH)
_TWO_PI = 2.0 * math.pi


def in_cone(xs: FloatArray, length: float = TILT_LENGTH, cone: float = CONE_HALF_ANGLE) -> BoolArray:
    """Rows of ``xs`` ``(n, 5)`` whose tilt ``|(u, v)| / length`` is within the round cone."""
    xs = np.atleast_2d(np.asarray(xs, float))
    return np.hypot(xs[:, 3], xs[:, 4]) <= length * cone * (1.0 + 1e-12)


def tilted_rotation(rot: FloatArray, a: float, b: float) -> FloatArray:
    """``rot · Rot((a, b, 0))`` (numpy wrapper of the compiled kernel, for tests and callers)."""
    out = np.empty((3, 3))
    _tilt_into(np.ascontiguousarray(rot, dtype=np.float64), float(a), float(b), out)
    return out


@njit(cache=True)
def _tilt_into(rot: np.ndarray, a: float, b: float, out: np.ndarray) -> None:
    """``out = rot · Rot(ω)``, ``ω = (a, b, 0)`` in the tool frame (Rodrigues); exactly ``rot`` at ``ω = 0``."""
    th = math.sqrt(a * a + b * b)
    if th == 0.0:
        out[:, :] = rot
        return
    kx, ky = a / th, b / th
    s, c = math.sin(th), 1.0 - math.cos(th)
    m00, m01, m02 = 1.0 + c * (kx * kx - 1.0), c * kx * ky, s * ky
    m10, m11, m12 = c * kx * ky, 1.0 + c * (ky * ky - 1.0), -s * kx
    m20, m21, m22 = -s * ky, s * kx, 1.0 - c
    for r in range(3):
        r0, r1, r2 = rot[r, 0], rot[r, 1], rot[r, 2]
        out[r, 0] = r0 * m00 + r1 * m10 + r2 * m20
        out[r, 1] = r0 * m01 + r1 * m11 + r2 * m21
        out[r, 2] = r0 * m02 + r1 * m12 + r2 * m22


@njit(cache=True, inline="always")
def _unwrap_to(q: np.ndarray, ref: np.ndarray) -> None:
    """Shift joints 4 and 6 of ``q`` by the multiple of 2π that puts them nearest ``ref``'s."""
    for j in (3, 5):
        q[j] += _TWO_PI * math.floor((ref[j] - q[j]) / _TWO_PI + 0.5)


@njit(cache=True)
def _ik_free(
    t: float,
    a: np.ndarray,
    d: np.ndarray,
    inv_len: float,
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
    r06: np.ndarray,
    r03: np.ndarray,
    r36: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Wrapped IK of the state ``a + t d`` (5-D) into ``out``: the tilted pose's IK on the branch."""
    wx = a[0] + t * d[0] - base_t[0]
    wy = a[1] + t * d[1] - base_t[1]
    wz = a[2] + t * d[2] - base_t[2]
    px = base_r[0, 0] * wx + base_r[1, 0] * wy + base_r[2, 0] * wz
    py = base_r[0, 1] * wx + base_r[1, 1] * wy + base_r[2, 1] * wz
    pz = base_r[0, 2] * wx + base_r[1, 2] * wy + base_r[2, 2] * wz
    _tilt_into(rot, (a[3] + t * d[3]) * inv_len, (a[4] + t * d[4]) * inv_len, r06)
    return _ik_point(r06, px, py, pz, branch, alpha, offset, lower, upper, l2, l3, sh_h, wrist, r03, r36, out)


@njit(cache=True)
def _free_ik_rows(
    p_base: np.ndarray,
    tilts: np.ndarray,
    inv_len: float,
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
) -> tuple[np.ndarray, np.ndarray]:
    """Wrapped IK of base-frame tool-tip positions ``(n, 3)`` at tilts ``(n, 2)`` (``L a, L b``): ``(q, ok)``."""
    n = p_base.shape[0]
    q = np.empty((n, 6))
    ok = np.zeros(n, dtype=np.bool_)
    r06, r03, r36 = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for i in range(n):
        _tilt_into(rot, tilts[i, 0] * inv_len, tilts[i, 1] * inv_len, r06)
        ok[i] = _ik_point(
            r06,
            p_base[i, 0],
            p_base[i, 1],
            p_base[i, 2],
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
            q[i],
        )
    return q, ok


@njit(cache=True)
def _free_ik_world(
    x: np.ndarray,
    inv_len: float,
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
    ok = _ik_free(
        0.0,
        x,
        x,
        inv_len,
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
        np.empty((3, 3)),
        q,
    )
    return q, ok


@njit(cache=True)
def _free_edge_coarse(
    a: np.ndarray,
    b: np.ndarray,
    step: float,
    q0: np.ndarray,
    inv_len: float,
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
    """IK at ``t = 0, 1/n, …, 1`` along the 5-D segment a→b, one sample per ``step`` of its length, joints 4 and 6
    unwrapped along the samples (the first to ``q0`` unless it is NaN): ``(t, q, status)`` with status 0 ok,
    1 IK failure (then empty). The unwrapped joints are limit-checked by :func:`_free_edge_refine`."""
    d = b - a
    length = 0.0
    for k in range(5):
        length += d[k] * d[k]
    m = max(1, int(math.ceil(math.sqrt(length) / step))) + 1
    t = np.linspace(0.0, 1.0, m)
    r06, r03, r36 = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    qs = np.empty((m, 6))
    for i in range(m):
        if not _ik_free(
            t[i],
            a,
            d,
            inv_len,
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
            r06,
            r03,
            r36,
            qs[i],
        ):
            return t[:0], qs[:0], 1
        if i > 0:
            _unwrap_to(qs[i], qs[i - 1])
        elif not math.isnan(q0[0]):
            _unwrap_to(qs[i], q0)
    return t, qs, 0


@njit(cache=True)
def _free_edge_refine(
    a: np.ndarray,
    b: np.ndarray,
    t: np.ndarray,
    qs: np.ndarray,
    max_sweep: float,
    inv_len: float,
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
    """Refine ``(t, qs)`` of the 5-D segment a→b until no arm point moves more than ``max_sweep`` per step
    (the rule and caps of :func:`towerbench.robot.ik_compiled._task_edge_refine`); each round re-unwraps joints 4
    and 6 of every sample to its predecessor (FK, hence the geometry, is 2π-periodic). Returns
    ``(qs, new, status)``: status 0 ok, 1 IK failure or an unwrapped joint outside its limits, 2 IK
    discontinuity, 3 no convergence."""
    d = b - a
    m = t.shape[0]
    n_input = m
    r06, r03, r36 = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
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
                if t[i + 1] - t[i] < 1e-7:  # IK jumps (a branch flip: joints 4 and 6 by π)
                    return empty, none, 2
            ks[i] = min(max(k, 1), MAX_SPLIT)
            total += ks[i]
        if done:
            for i in range(m):
                for j in (3, 5):
                    if not (lower[j] - 1e-12 <= qs[i, j] <= upper[j] + 1e-12):
                        return empty, none, 1
            return qs, new, 0
        if total > max(MAX_SAMPLES_MIN, MAX_SAMPLES_FACTOR * n_input):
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
            if c > 0:
                _unwrap_to(nq[c], nq[c - 1])
            nends[c] = ends[i]
            nrots[c] = rots[i]
            nnew[c] = new[i]
            c += 1
            if i == m - 1:
                break
            for j in range(1, ks[i]):
                nt[c] = t[i] + (t[i + 1] - t[i]) * j / ks[i]
                if not _ik_free(
                    nt[c],
                    a,
                    d,
                    inv_len,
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
                    r06,
                    r03,
                    r36,
                    nq[c],
                ):
                    return empty, none, 1
                _unwrap_to(nq[c], nq[c - 1])
                sample_geometry_into(nq[c], mdh, cp0, cp1, cframe, nrots[c], oo, nends[c])
                c += 1
        t, qs, ends, rots, new, m = nt, nq, nends, nrots, nnew, total
    return empty, none, 3


class TaskFreeEdge:
    """Compiled ``task_free`` IK and edges of one query (the interface of :class:`~towerbench.robot.ik_compiled.
    TaskEdge`, on 5-D states ``(x, y, z, L a, L b)``).

    Args:
        tool_rot_base: The query's tool orientation (tilt 0) in the arm's base frame (3, 3).
        base_pose: Arm base pose in the world (4, 4).
        branch: IK branch (0..7).
        radii: Global sweep radii (:func:`towerbench.robot.sweep.joint_sweep_radii`).
        tilt_length: Lever of the tilt (m/rad), :data:`TILT_LENGTH` by default.
        max_rounds: Refinement rounds before giving up (status 3).
    """

    def __init__(
        self,
        tool_rot_base: FloatArray,
        base_pose: FloatArray,
        branch: int,
        radii: FloatArray,
        tilt_length: float = TILT_LENGTH,
        max_rounds: int = 8,
    ) -> None:
        if not 0 <= branch < 8:
            raise ValueError(f"branch must be in 0..7, got {branch}")
        if not tilt_length > 0:
            raise ValueError(f"tilt_length must be positive, got {tilt_length}")
        pose = np.asarray(base_pose, dtype=np.float64)
        self.tilt_length = float(tilt_length)
        self._base = pose
        self._inv_len = 1.0 / self.tilt_length
        self._ik_args = (
            np.ascontiguousarray(tool_rot_base, dtype=np.float64),
            np.ascontiguousarray(pose[:3, :3]),
            np.ascontiguousarray(pose[:3, 3]),
            int(branch),
            *_CONSTS,
        )
        self._radii = np.ascontiguousarray(radii, dtype=np.float64)
        self._sweep_args = (self._radii, int(max_rounds), MDH_ROWS, *ARM_CAPSULES[:4])

    def ik(self, x: FloatArray) -> FloatArray | None:
        """Joints (wrapped IK) of state ``x`` (5,), or None outside reach or the joint limits."""
        q, ok = _free_ik_world(_vec5(x), self._inv_len, *self._ik_args)
        return q if ok else None

    def ik_batch(self, xs: FloatArray) -> FloatArray:
        """Joints of the rows of ``xs`` ``(n, 5)``; rows without IK (or outside the limits) are NaN."""
        xs = np.ascontiguousarray(np.atleast_2d(np.asarray(xs, dtype=np.float64)))
        if xs.shape[1] != 5:
            raise ValueError(f"task_free states have 5 coordinates (x, y, z, L a, L b), got shape {xs.shape}")
        # the base-frame positions as the task space computes them (numpy), so tilt 0 gives its joints exactly
        p_base = np.ascontiguousarray((xs[:, :3] - self._base[:3, 3]) @ self._base[:3, :3])
        q, ok = _free_ik_rows(p_base, np.ascontiguousarray(xs[:, 3:]), self._inv_len, *self._ik_args)
        q[~ok] = np.nan
        return q

    def coarse(self, a: FloatArray, b: FloatArray, step: float) -> tuple[FloatArray, FloatArray, int]:
        """``(t, q, status)``: IK samples one ``step`` of 5-D length apart (status 0 ok, 1 IK failure)."""
        return _free_edge_coarse(_vec5(a), _vec5(b), float(step), _NO_Q0, self._inv_len, *self._ik_args)

    def refine(
        self, a: FloatArray, b: FloatArray, t: FloatArray, qs: FloatArray, max_sweep: float
    ) -> tuple[FloatArray, BoolArray, int]:
        """``(q, new, status)``: :func:`_free_edge_refine` of the samples ``(t, qs)`` of :meth:`coarse`."""
        return _free_edge_refine(
            _vec5(a), _vec5(b), t, qs, float(max_sweep), self._inv_len, *self._sweep_args, *self._ik_args
        )

    def joints(
        self, a: FloatArray, b: FloatArray, max_sweep: float, q0: FloatArray | None = None
    ) -> tuple[FloatArray, int]:
        """``(q, status)``: the refined samples of the edge a→b (status as :func:`_free_edge_refine`); with
        ``q0`` (the configuration the motion starts from, equal to the IK of ``a`` up to 2π in joints 4 and 6)
        the samples continue from it."""
        a, b = _vec5(a), _vec5(b)
        q0 = _NO_Q0 if q0 is None else np.ascontiguousarray(q0, dtype=np.float64)
        t, qs, status = _free_edge_coarse(a, b, float(max_sweep), q0, self._inv_len, *self._ik_args)
        if status != 0:
            return qs, status
        qs, _, status = _free_edge_refine(
            a, b, t, qs, float(max_sweep), self._inv_len, *self._sweep_args, *self._ik_args
        )
        return qs, status

    def joints_reference(
        self, a: FloatArray, b: FloatArray, max_sweep: float, q0: FloatArray | None = None
    ) -> FloatArray | None:
        """Numpy reference of :meth:`joints` (the same sampling, unwrapping and refinement; None where it fails)."""
        a, b = _vec5(a), _vec5(b)
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_sweep))
        t = np.linspace(0.0, 1.0, n + 1)
        n_coarse = n + 1
        lower, upper = _CONSTS[2], _CONSTS[3]
        for _ in range(self._sweep_args[1]):
            qs = self.ik_batch(a + t[:, None] * (b - a))
            if np.isnan(qs).any():
                return None
            prev = q0
            for q in qs:  # sequential unwrap of joints 4 and 6 (the compiled rule)
                if prev is not None:
                    q[[3, 5]] += 2 * np.pi * np.floor((prev[[3, 5]] - q[[3, 5]]) / (2 * np.pi) + 0.5)
                prev = q
            k = np.ceil(edge_sweeps(qs, self._radii) / max_sweep).astype(int)
            if (k <= 1).all():
                inside = (qs >= lower - 1e-12) & (qs <= upper + 1e-12)
                return qs if inside.all() else None
            t = subdivide(t, k, n_coarse)  # None: IK jumps (a branch discontinuity) or too many samples
            if t is None:
                return None
        return None


_NO_Q0 = np.full(6, np.nan)


def _vec5(x: FloatArray) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != (5,):
        raise ValueError(f"a task_free state has 5 coordinates (x, y, z, L a, L b), got shape {x.shape}")
    return x
