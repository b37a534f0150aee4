"""Kinematics of the ``task_free`` tier: tool-tip position plus a rotation ψ of the tool about its own axis.

A ``task_free`` state is ``x = (p, w)``: the tool-tip position ``p`` (world frame, m) and ``w = ψ · L``, the
rotation ψ of the tool about its own axis relative to the query's tool rotation, expressed as an arc length
with the lever :data:`PSI_LENGTH` ``L`` (m/rad). Storing ``w`` rather than ψ makes the planning space
Euclidean in metres: every planner's own Euclidean metric (trees, RRT* radii, informed ellipsoids, OMPL's
real-vector space) *is* the documented weighted metric ``sqrt(|Δp|² + (L Δψ)²)``, with no planner knowing
about ψ. ``w`` is a bounded real coordinate, ψ ∈ [−π, π] (no wrap-around).

The tool frame is MDH frame 6 moved ``TOOL_LENGTH`` along ``z6``, so the tool axis *is* joint 6's axis and
a rotation about it is a rotation of joint 6 alone: the pose ``(p, R · Rz(ψ))`` has the joints of ``(p, R)``
with ``θ6 + ψ``. IK is therefore the query's fixed-branch analytic IK of :mod:`towerbench.robot.ik_compiled`
at the query's rotation, then ``θ6 += ψ`` (not the IK of the rotated pose, whose ``θ6`` wraps at ±π: the
wrap would be a spurious jump, joint 6 spans ±2π). With the IK's ``θ6 ∈ (−π, π]`` and ψ ∈ [−π, π], ``θ6 + ψ``
stays inside joint 6's limits.

Consequence, measured in ``tests/test_task_free.py``: ψ moves only link6 and the tool, whose collision
capsules lie on the joint-6 axis, and the Yoshikawa manipulability and the IK branch do not depend on
``θ6``. For this arm ψ changes neither collisions nor singularity distance: a ``task_free`` query is feasible
exactly when its ``task`` query is, and ψ only adds a dimension.

:data:`PSI_LENGTH` is the largest distance of that rotating geometry from the axis (the flange rim,
0.035 m): for a pure ψ motion the metric then equals the largest arm-point displacement's chord bound, so
``resolution = max_sweep`` means the same along ψ as along the tool-tip translation. (The wrist-to-tool-tip
distance would be the lever of a *tilt* of the tool axis, which ψ is not.)

Edges (:class:`TaskFreeEdge`, the same interface as :class:`~towerbench.robot.ik_compiled.TaskEdge`): the
tool tip moves on the straight segment and ψ linearly with it; samples one ``step`` of 4-D length apart are
refined until the chord + curvature bound of :func:`towerbench.robot.sweep.segment_sweep` — with ``θ6``
including ψ, so the rotation is in the bound — moves no arm point more than ``max_sweep`` per step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.robot.fk_compiled import MDH_ROWS
from towerbench.robot.ik_compiled import (
    _CONSTS,
    MAX_SAMPLES_FACTOR,
    MAX_SAMPLES_MIN,
    MAX_SPLIT,
    _ik_on_segment,
    ik_branch_compiled,
)
from towerbench.robot.sweep import ARM_CAPSULES, edge_sweeps, sample_geometry_into, segment_sweep
from towerbench.types import BoolArray, FloatArray

__all__ = ["PSI_BOUND", "PSI_LENGTH", "TaskFreeEdge", "psi_length"]

#: Bound of ψ (rad): ψ ∈ [−PSI_BOUND, PSI_BOUND], a bounded real coordinate.
PSI_BOUND = math.pi


def psi_length() -> float:
    """Largest distance (m) from the joint-6 axis of the collision geometry joint 6 turns (link6, tool)."""
    p0, p1, rad, frame, _ = ARM_CAPSULES
    on6 = frame == 6
    radial = np.maximum(np.hypot(p0[on6, 0], p0[on6, 1]), np.hypot(p1[on6, 0], p1[on6, 1]))
    return float((radial + rad[on6]).max())


#: Lever of ψ in the metric (m/rad): the state's fourth coordinate is ``ψ · PSI_LENGTH``.
PSI_LENGTH = psi_length()


@njit(cache=True, inline="always")
def _ik_free(
    t: float, a: np.ndarray, d: np.ndarray, inv_len: float, rot: np.ndarray, base_r: np.ndarray,
    base_t: np.ndarray, branch: int, alpha: np.ndarray, offset: np.ndarray, lower: np.ndarray,
    upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float, r03: np.ndarray, r36: np.ndarray,
    out: np.ndarray,
) -> bool:
    """IK of the state ``a + t d`` (4-D) into ``out``: the position's IK on the branch, then ``θ6 += ψ``."""
    if not _ik_on_segment(t, a, d, rot, base_r, base_t, branch, alpha, offset, lower, upper, l2, l3, sh_h, wrist,
                          r03, r36, out):
        return False
    out[5] += (a[3] + t * d[3]) * inv_len
    return lower[5] - 1e-12 <= out[5] <= upper[5] + 1e-12


@njit(cache=True)
def _free_ik_world(
    x: np.ndarray, inv_len: float, rot: np.ndarray, base_r: np.ndarray, base_t: np.ndarray, branch: int,
    alpha: np.ndarray, offset: np.ndarray, lower: np.ndarray, upper: np.ndarray, l2: float, l3: float,
    sh_h: float, wrist: float,
) -> tuple[np.ndarray, bool]:
    q = np.empty(6)
    ok = _ik_free(0.0, x, x, inv_len, rot, base_r, base_t, branch, alpha, offset, lower, upper, l2, l3, sh_h,
                  wrist, np.empty((3, 3)), np.empty((3, 3)), q)
    return q, ok


@njit(cache=True)
def _free_edge_coarse(
    a: np.ndarray, b: np.ndarray, step: float, inv_len: float, rot: np.ndarray, base_r: np.ndarray,
    base_t: np.ndarray, branch: int, alpha: np.ndarray, offset: np.ndarray, lower: np.ndarray,
    upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """IK at ``t = 0, 1/n, …, 1`` along the 4-D segment a→b, one sample per ``step`` of its length:
    ``(t, q, status)`` with status 0 ok, 1 IK failure (then empty)."""
    d = b - a
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3])
    m = max(1, int(math.ceil(length / step))) + 1
    t = np.linspace(0.0, 1.0, m)
    r03 = np.empty((3, 3))
    r36 = np.empty((3, 3))
    qs = np.empty((m, 6))
    for i in range(m):
        if not _ik_free(t[i], a, d, inv_len, rot, base_r, base_t, branch, alpha, offset, lower, upper, l2, l3,
                        sh_h, wrist, r03, r36, qs[i]):
            return t[:0], qs[:0], 1
    return t, qs, 0


@njit(cache=True)
def _free_edge_refine(
    a: np.ndarray, b: np.ndarray, t: np.ndarray, qs: np.ndarray, max_sweep: float, inv_len: float,
    radii: np.ndarray, max_rounds: int, mdh: np.ndarray, cp0: np.ndarray, cp1: np.ndarray, crad: np.ndarray,
    cframe: np.ndarray, rot: np.ndarray, base_r: np.ndarray, base_t: np.ndarray, branch: int, alpha: np.ndarray,
    offset: np.ndarray, lower: np.ndarray, upper: np.ndarray, l2: float, l3: float, sh_h: float, wrist: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Refine ``(t, qs)`` of the 4-D segment a→b until no arm point moves more than ``max_sweep`` per step
    (the same rule and caps as :func:`towerbench.robot.ik_compiled._task_edge_refine`, with ψ in ``θ6``).
    Returns ``(qs, new, status)``: status 0 ok, 1 IK failure, 2 IK discontinuity, 3 no convergence."""
    d = b - a
    m = t.shape[0]
    n_input = m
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
            ks[i] = min(max(k, 1), MAX_SPLIT)
            total += ks[i]
        if done:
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
            nends[c] = ends[i]
            nrots[c] = rots[i]
            nnew[c] = new[i]
            c += 1
            if i == m - 1:
                break
            for j in range(1, ks[i]):
                nt[c] = t[i] + (t[i + 1] - t[i]) * j / ks[i]
                if not _ik_free(nt[c], a, d, inv_len, rot, base_r, base_t, branch, alpha, offset, lower, upper,
                                l2, l3, sh_h, wrist, r03, r36, nq[c]):
                    return empty, none, 1
                sample_geometry_into(nq[c], mdh, cp0, cp1, cframe, nrots[c], oo, nends[c])
                c += 1
        t, qs, ends, rots, new, m = nt, nq, nends, nrots, nnew, total
    return empty, none, 3


class TaskFreeEdge:
    """Compiled ``task_free`` IK and edges of one query (the interface of :class:`~towerbench.robot.ik_compiled.
    TaskEdge`, on 4-D states ``(x, y, z, ψ · psi_length)``).

    Args:
        tool_rot_base: The query's tool orientation (ψ = 0) in the arm's base frame (3, 3).
        base_pose: Arm base pose in the world (4, 4).
        branch: IK branch (0..7).
        radii: Global sweep radii (:func:`towerbench.robot.sweep.joint_sweep_radii`).
        psi_length: Lever of ψ (m/rad), :data:`PSI_LENGTH` by default.
        max_rounds: Refinement rounds before giving up (status 3).
    """

    def __init__(
        self,
        tool_rot_base: FloatArray,
        base_pose: FloatArray,
        branch: int,
        radii: FloatArray,
        psi_length: float = PSI_LENGTH,
        max_rounds: int = 8,
    ) -> None:
        if not 0 <= branch < 8:
            raise ValueError(f"branch must be in 0..7, got {branch}")
        if not psi_length > 0:
            raise ValueError(f"psi_length must be positive, got {psi_length}")
        pose = np.asarray(base_pose, dtype=np.float64)
        self.psi_length = float(psi_length)
        self._inv_len = 1.0 / self.psi_length
        self._branch = int(branch)
        self._rot = np.ascontiguousarray(tool_rot_base, dtype=np.float64)
        self._base = pose
        self._ik_args = (
            self._rot, np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3]), self._branch, *_CONSTS,
        )
        self._radii = np.ascontiguousarray(radii, dtype=np.float64)
        self._sweep_args = (self._radii, int(max_rounds), MDH_ROWS, *ARM_CAPSULES[:4])

    def ik(self, x: FloatArray) -> FloatArray | None:
        """Joints of state ``x`` (4,), or None outside reach or the joint limits."""
        q, ok = _free_ik_world(_vec4(x), self._inv_len, *self._ik_args)
        return q if ok else None

    def ik_batch(self, xs: FloatArray) -> FloatArray:
        """Joints of the rows of ``xs`` ``(n, 4)``; rows without IK (or outside the limits) are NaN."""
        xs = np.atleast_2d(np.asarray(xs, dtype=np.float64))
        p_base = (xs[:, :3] - self._base[:3, 3]) @ self._base[:3, :3]
        t = np.broadcast_to(np.eye(4), (len(xs), 4, 4)).copy()
        t[:, :3, :3] = self._rot
        t[:, :3, 3] = p_base
        q, ok = ik_branch_compiled(t, self._branch)
        q[:, 5] += xs[:, 3] * self._inv_len
        ok &= (q[:, 5] >= _CONSTS[2][5] - 1e-12) & (q[:, 5] <= _CONSTS[3][5] + 1e-12)
        q[~ok] = np.nan
        return q

    def coarse(self, a: FloatArray, b: FloatArray, step: float) -> tuple[FloatArray, FloatArray, int]:
        """``(t, q, status)``: IK samples one ``step`` of 4-D length apart (status 0 ok, 1 IK failure)."""
        return _free_edge_coarse(_vec4(a), _vec4(b), float(step), self._inv_len, *self._ik_args)

    def refine(
        self, a: FloatArray, b: FloatArray, t: FloatArray, qs: FloatArray, max_sweep: float
    ) -> tuple[FloatArray, BoolArray, int]:
        """``(q, new, status)``: :func:`_free_edge_refine` of the samples ``(t, qs)`` of :meth:`coarse`."""
        return _free_edge_refine(
            _vec4(a), _vec4(b), t, qs, float(max_sweep), self._inv_len, *self._sweep_args, *self._ik_args
        )

    def joints(self, a: FloatArray, b: FloatArray, max_sweep: float) -> tuple[FloatArray, int]:
        """``(q, status)``: the refined samples of the edge a→b (status as :func:`_free_edge_refine`)."""
        a, b = _vec4(a), _vec4(b)
        t, qs, status = _free_edge_coarse(a, b, float(max_sweep), self._inv_len, *self._ik_args)
        if status != 0:
            return qs, status
        qs, _, status = _free_edge_refine(
            a, b, t, qs, float(max_sweep), self._inv_len, *self._sweep_args, *self._ik_args
        )
        return qs, status

    def joints_reference(self, a: FloatArray, b: FloatArray, max_sweep: float) -> FloatArray | None:
        """Numpy reference of :meth:`joints` (the same sampling and refinement; None where it fails)."""
        a, b = _vec4(a), _vec4(b)
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_sweep))
        t = np.linspace(0.0, 1.0, n + 1)
        n_coarse = n + 1
        for _ in range(self._sweep_args[1]):
            qs = self.ik_batch(a + t[:, None] * (b - a))
            if np.isnan(qs).any():
                return None
            k = np.ceil(edge_sweeps(qs, self._radii) / max_sweep).astype(int)
            if (k <= 1).all():
                return qs
            dt = np.diff(t)
            if (dt[k > 1] < 1e-7).any():
                return None
            k = np.clip(k, 1, MAX_SPLIT)
            if k.sum() + 1 > max(MAX_SAMPLES_MIN, MAX_SAMPLES_FACTOR * n_coarse):
                return None
            seg = np.repeat(np.arange(len(k)), k)
            frac = (np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
            t = np.append(t[seg] + frac * dt[seg], 1.0)
        return None


def _vec4(x: FloatArray) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != (4,):
        raise ValueError(f"a task_free state has 4 coordinates (x, y, z, ψ·L), got shape {x.shape}")
    return x
