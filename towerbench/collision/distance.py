"""Fast per-link clearances: the arm's capsules against the tower primitives, in numba (no PyBullet).

:class:`LinkClearances` answers what :meth:`towerbench.world.World.link_clearances` answers — the signed
distance from each arm link (``robot.ARM_LINKS`` order) to the tower, capped — at a few µs per
configuration instead of seven PyBullet ``getClosestPoints`` calls. What it computes:

* the arm links are their exact capsules (:data:`towerbench.robot.sweep.ARM_CAPSULES`, the geometry
  PyBullet loads), the tower primitives are the fast checker's (boxes exact, cylinders padded by
  :data:`towerbench.collision.fast.CYLINDER_PAD` so they contain PyBullet's hull-with-margin cylinders);
* capsule ``(a, b, r)`` to a convex primitive ``P``: ``min_t sdf_P(a + t (b − a)) − r``. A convex body's
  signed distance function is convex, so along the segment it is a convex function of ``t``: golden-section
  search brackets its minimum, and because the SDF is 1-Lipschitz the best value found minus
  ``bracket × |b − a|`` is a lower bound of the minimum. The result is therefore a *lower bound* of the
  distance from the capsule to the padded primitive, tight to :data:`TOLERANCE`;
* pairs are pruned by bounding spheres (a capsule's about its midpoint, a primitive's about its centre)
  against the link's best value so far, so most of the tower is skipped.

Where the link is clear of the tower the value is a lower bound of PyBullet's distance: exact on boxes (up
to :data:`TOLERANCE`), up to ~1 mm low near cylinders (the pad minus PyBullet's own cylinder margin);
``tests/envs/test_env_clearance.py`` bounds the error on random configurations. Where a link *penetrates* a
primitive the value is negative but is the depth of the deepest capsule-axis point, not PyBullet's
penetration depth (the environments never observe such states: the arm stops before a collision).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.collision.compiled import _sdf
from towerbench.collision.fast import SceneLike, _bound_radius, _pack_tower
from towerbench.errors import ConfigError
from towerbench.robot.fk_compiled import MDH_ROWS, _manipulability, fk_into
from towerbench.robot.mdh import TOOL_LENGTH
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.types import FloatArray

#: Bracket (m of segment length) at which the golden-section search stops; subtracted from the result.
TOLERANCE = 1e-7
_INV_PHI = 0.5 * (math.sqrt(5.0) - 1.0)
TOOL = float(TOOL_LENGTH)


@njit(cache=True)
def _segment_sdf_lower(j, kind, rot, ctr, par, ax, ay, az, ex, ey, ez, length, tol, stop) -> float:  # noqa: ANN001
    """Lower bound (within ``tol``) of ``min_t sdf_j(a + t e)``, ``t ∈ [0, 1]``, by golden-section search.

    Returns early, with a lower bound ``>= stop``, once the bracket shows the minimum cannot be below ``stop``.
    """
    lo = 0.0
    hi = 1.0
    x1 = hi - _INV_PHI
    x2 = lo + _INV_PHI
    f1 = _sdf(j, kind, rot, ctr, par, ax + x1 * ex, ay + x1 * ey, az + x1 * ez)
    f2 = _sdf(j, kind, rot, ctr, par, ax + x2 * ex, ay + x2 * ey, az + x2 * ez)
    while (hi - lo) * length > tol:
        if min(f1, f2) - (hi - lo) * length >= stop:
            break  # a lower bound at every step: the minimiser and x1, x2 all lie in [lo, hi]
        if f1 <= f2:
            hi = x2
            x2 = x1
            f2 = f1
            x1 = hi - _INV_PHI * (hi - lo)
            f1 = _sdf(j, kind, rot, ctr, par, ax + x1 * ex, ay + x1 * ey, az + x1 * ez)
        else:
            lo = x1
            x1 = x2
            f1 = f2
            x2 = lo + _INV_PHI * (hi - lo)
            f2 = _sdf(j, kind, rot, ctr, par, ax + x2 * ex, ay + x2 * ey, az + x2 * ez)
    # the minimiser lies in [lo, hi], and so does the best point evaluated; the SDF is 1-Lipschitz
    return min(f1, f2) - (hi - lo) * length


@njit(cache=True)
def link_clearances_into(q, mdh, caps, tower, bound_r, allowed, cap, tol, rr, oo, out) -> None:  # noqa: ANN001
    """Per-link lower bounds of the capsule–primitive signed distance at ``q``, capped at ``cap``, into ``out``.

    ``caps`` is :data:`ARM_CAPSULES` (ends in MDH frames, radii, frames, per-link starts), ``tower`` the
    packed primitives (base frame), ``bound_r`` their bounding radii and ``allowed[k, j]`` whether link
    ``k`` is measured against primitive ``j``; ``rr``/``oo`` are FK scratch.
    """
    c0, c1, cr, cf, cstart = caps
    kind, rot, ctr, par = tower
    fk_into(q, mdh, rr, oo)
    for k in range(cstart.shape[0] - 1):
        best = cap
        for c in range(cstart[k], cstart[k + 1]):
            f = cf[c]
            ax = rr[f, 0, 0] * c0[c, 0] + rr[f, 0, 1] * c0[c, 1] + rr[f, 0, 2] * c0[c, 2] + oo[f, 0]
            ay = rr[f, 1, 0] * c0[c, 0] + rr[f, 1, 1] * c0[c, 1] + rr[f, 1, 2] * c0[c, 2] + oo[f, 1]
            az = rr[f, 2, 0] * c0[c, 0] + rr[f, 2, 1] * c0[c, 1] + rr[f, 2, 2] * c0[c, 2] + oo[f, 2]
            bx = rr[f, 0, 0] * c1[c, 0] + rr[f, 0, 1] * c1[c, 1] + rr[f, 0, 2] * c1[c, 2] + oo[f, 0]
            by = rr[f, 1, 0] * c1[c, 0] + rr[f, 1, 1] * c1[c, 1] + rr[f, 1, 2] * c1[c, 2] + oo[f, 1]
            bz = rr[f, 2, 0] * c1[c, 0] + rr[f, 2, 1] * c1[c, 1] + rr[f, 2, 2] * c1[c, 2] + oo[f, 2]
            ex = bx - ax
            ey = by - ay
            ez = bz - az
            length = math.sqrt(ex * ex + ey * ey + ez * ez)
            mx = ax + 0.5 * ex
            my = ay + 0.5 * ey
            mz = az + 0.5 * ez
            reach = 0.5 * length + cr[c]
            for j in range(kind.shape[0]):
                if not allowed[k, j]:
                    continue
                dx = mx - ctr[j, 0]
                dy = my - ctr[j, 1]
                dz = mz - ctr[j, 2]
                if math.sqrt(dx * dx + dy * dy + dz * dz) - bound_r[j] - reach >= best:
                    continue  # the bounding spheres are farther apart than the best so far
                # 1-Lipschitz SDF: no point of the segment is closer than sdf(midpoint) − length / 2
                if _sdf(j, kind, rot, ctr, par, mx, my, mz) - 0.5 * length - cr[c] >= best:
                    continue
                if length > 0.0:
                    stop = best + cr[c]
                    d = _segment_sdf_lower(j, kind, rot, ctr, par, ax, ay, az, ex, ey, ez, length, tol, stop) - cr[c]
                else:
                    d = _sdf(j, kind, rot, ctr, par, ax, ay, az) - cr[c]
                if d < best:
                    best = d
        out[k] = best


@njit(cache=True)
def link_clearances_batch(qs, mdh, caps, tower, bound_r, allowed, cap, tol):  # noqa: ANN001, ANN202
    """:func:`link_clearances_into` over the rows of ``qs``: ``(n, n_links)``."""
    rr = np.empty((7, 3, 3))
    oo = np.empty((7, 3))
    out = np.empty((qs.shape[0], caps[4].shape[0] - 1))
    for n in range(qs.shape[0]):
        link_clearances_into(qs[n], mdh, caps, tower, bound_r, allowed, cap, tol, rr, oo, out[n])
    return out


@njit(cache=True)
def tool_tip_into(q, mdh, tool, rr, oo, out) -> None:  # noqa: ANN001
    """Tool-tip position (base frame) at ``q`` into ``out``: frame 6's origin moved ``tool`` along z6."""
    fk_into(q, mdh, rr, oo)
    for r in range(3):
        out[r] = oo[6, r] + tool * rr[6, r, 2]


@njit(cache=True)
def observe_into(q, mdh, tool, caps, tower, bound_r, allowed, cap, tol, rr, oo, tip, clear) -> float:  # noqa: ANN001
    """One call for an observation: tool tip (base frame) into ``tip``, link clearances into ``clear``,
    and the TCP manipulability ``|det J|`` returned."""
    link_clearances_into(q, mdh, caps, tower, bound_r, allowed, cap, tol, rr, oo, clear)
    tool_tip_into(q, mdh, tool, rr, oo, tip)
    return _manipulability(q, mdh, tool)


class LinkClearances:
    """Per-link arm–tower clearances of a world from the compiled capsule distance (no PyBullet).

    Args:
        world: A :class:`towerbench.world.World` or :class:`towerbench.collision.SceneData`.
        tolerance: Golden-section bracket (m); the result is a lower bound within it.

    Raises:
        ConfigError: A non-positive ``tolerance``.
    """

    def __init__(self, world: SceneLike, tolerance: float = TOLERANCE) -> None:
        if not (tolerance > 0 and math.isfinite(tolerance)):
            raise ConfigError(f"tolerance must be a positive distance in metres, got {tolerance}")
        self.tolerance = float(tolerance)
        self.base_pose = np.array(world.base_pose, float)
        base_inv = np.linalg.inv(self.base_pose)
        self._tower = _pack_tower(list(world.primitives), base_inv)
        self._bound = _bound_radius(self._tower[0], self._tower[3])
        self._allowed = np.ones((len(ARM_CAPSULES[4]) - 1, len(self._tower[0])), np.bool_)
        self._rr = np.empty((7, 3, 3))
        self._oo = np.empty((7, 3))
        self.n_links = len(ARM_CAPSULES[4]) - 1

    @property
    def packed(self) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
        """``(primitives, bounding radii, allowed)`` as :func:`link_clearances_into` takes them."""
        return self._tower, self._bound, self._allowed

    def __call__(self, q: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """Lower bounds (m) of each link's signed distance to the tower at ``q`` (6,), capped at ``max_distance``."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        if q.shape != (6,):
            raise ConfigError(f"a configuration has 6 joints, got shape {q.shape}")
        out = np.empty(self.n_links)
        link_clearances_into(
            q,
            MDH_ROWS,
            ARM_CAPSULES,
            self._tower,
            self._bound,
            self._allowed,
            float(max_distance),
            self.tolerance,
            self._rr,
            self._oo,
            out,
        )
        return out

    def batch(self, qs: FloatArray, max_distance: float = 0.5) -> FloatArray:
        """:meth:`__call__` over the rows of ``qs`` ``(n, 6)``: ``(n, n_links)``."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        if qs.shape[-1] != 6:
            raise ConfigError(f"configurations must have 6 joints, got shape {qs.shape}")
        return link_clearances_batch(
            qs, MDH_ROWS, ARM_CAPSULES, self._tower, self._bound, self._allowed, float(max_distance), self.tolerance
        )

    def observe(self, q: FloatArray, max_distance: float = 0.5) -> tuple[FloatArray, FloatArray, float]:
        """``(tool tip (world, m), link clearances (m, capped), manipulability |det J|)`` at ``q`` in one call."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        if q.shape != (6,):
            raise ConfigError(f"a configuration has 6 joints, got shape {q.shape}")
        tip = np.empty(3)
        clear = np.empty(self.n_links)
        tower, bound, allowed = self.packed
        rr, oo = self._rr, self._oo
        tol = self.tolerance
        manip = observe_into(q, MDH_ROWS, TOOL, ARM_CAPSULES, tower, bound, allowed, float(max_distance), tol, rr, oo,
                             tip, clear)  # fmt: skip
        return self.base_pose[:3, :3] @ tip + self.base_pose[:3, 3], clear, float(manip)

    def tool_tip(self, q: FloatArray) -> FloatArray:
        """World position (m) of the tool tip at ``q`` (6,), from the compiled FK."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        tip = np.empty(3)
        tool_tip_into(q, MDH_ROWS, float(TOOL_LENGTH), self._rr, self._oo, tip)
        return self.base_pose[:3, :3] @ tip + self.base_pose[:3, 3]
