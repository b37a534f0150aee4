"""A two-stage conservative screen of motions, in order: the fast checker, then exact capsules.

:class:`MotionScreen` finds, along a sampled motion, the first configuration the exact checker *might* call
in collision, so that only those need the exact (PyBullet) confirmation:

1. the fast checker's sphere cover (:class:`towerbench.collision.FastChecker`, ~1.5 µs a configuration)
   clears most configurations; a configuration it calls free is free;
2. a configuration it flags is re-examined with the arm's exact capsules (the geometry PyBullet loads)
   instead of the covering spheres: arm–arm pairs with the fast checker's own capsule–capsule test, arm–tower
   and arm–platform pairs with the capsule–primitive distance of :mod:`towerbench.collision.distance` (a
   lower bound of PyBullet's, against the same padded primitives) compared with ``margin + slack`` and
   ``self_margin + slack``. Only a configuration flagged by one of them is returned.

Stage 2 is as conservative as stage 1 where stage 1 is tightest: the sphere cover's end spheres exceed the
capsule radius by :data:`towerbench.collision.spheres.COVER_EPS` (1 µm), stage 2's tests by
:data:`SCREEN_SLACK` (10 µm). It removes the flags due to the cover's ≤ 2 mm inflation (on random-action
rollouts of ``TowerArm-v0``, most of them arm–platform). The fast checker's behaviour is unchanged: this
module only adds a kernel over its packed data.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from towerbench.collision.compiled import _collides, _scratch
from towerbench.collision.distance import LinkClearances, link_clearances_into
from towerbench.collision.fast import FastChecker, _bound_radius
from towerbench.errors import ConfigError
from towerbench.robot.fk_compiled import MDH_ROWS
from towerbench.robot.sweep import ARM_CAPSULES
from towerbench.types import FloatArray

#: Added to the margins in stage 2 (m): a guard against PyBullet's round-off (measured ≤ 0.6 µm above the
#: capsule lower bound on random link–tower distances, ``tests/envs/test_env_clearance.py``).
SCREEN_SLACK = 1e-5


@njit(cache=True)
def _below(mdh, caps, q, packed, lim, tol, rr, oo, dist) -> bool:  # noqa: ANN001
    """Whether a link's capsule distance to the ``packed`` primitives (lower bound) is below ``lim``."""
    prims, bound, allowed = packed
    link_clearances_into(q, mdh, caps, prims, bound, allowed, lim, tol, rr, oo, dist)
    for k in range(dist.shape[0]):
        if dist[k] < lim:
            return True
    return False


@njit(cache=True)
def first_flag(
    qs, start, arm, tower, static, pairs, margin, self_margin, no_static, mdh, caps, ptower, pstatic, tol, slack
):  # noqa: ANN001, ANN201
    """``(index, n_screened)``: the first row ``>= start`` of ``qs`` the two-stage screen flags (-1: none)."""
    rr, oo, pw, lw, cw = _scratch(arm)
    rr2 = np.empty((7, 3, 3))
    oo2 = np.empty((7, 3))
    dist = np.empty(caps[4].shape[0] - 1)
    for n in range(start, qs.shape[0]):
        q = qs[n]
        if not _collides(q, arm, tower, static, pairs, margin, self_margin, rr, oo, pw, lw, cw):
            continue
        # arm–arm only: no sphere is within -inf of the tower, and no platform primitive is allowed
        if _collides(q, arm, tower, no_static, pairs, -math.inf, self_margin, rr, oo, pw, lw, cw):
            return n, n - start + 1
        if _below(mdh, caps, q, ptower, margin + slack, tol, rr2, oo2, dist):
            return n, n - start + 1
        if _below(mdh, caps, q, pstatic, self_margin + slack, tol, rr2, oo2, dist):
            return n, n - start + 1
    return -1, qs.shape[0] - start


class MotionScreen:
    """The two-stage screen over one world's fast checker and exact capsule distances.

    Args:
        checker: The world's :class:`FastChecker` (its packed arm, tower, platform, pairs and margins).
        clearances: The world's :class:`LinkClearances` (the tower's packed primitives).
        slack: See :data:`SCREEN_SLACK` (m, ≥ 0).

    Attributes:
        n_checks: Configurations screened so far.
    """

    def __init__(self, checker: FastChecker, clearances: LinkClearances, slack: float = SCREEN_SLACK) -> None:
        if not (slack >= 0 and math.isfinite(slack)):
            raise ConfigError(f"slack must be a non-negative distance in metres, got {slack}")
        self.checker = checker
        self.slack = float(slack)
        arm, tower, static, pairs, margin, self_margin = checker._args()
        # the platform primitives, measured against the arm links the self-collision pairs name
        static_prims, allowed_static = tuple(static[:4]), np.ascontiguousarray(static[-1])
        pstatic = (static_prims, _bound_radius(static_prims[0], static_prims[3]), allowed_static)
        no_static = (*static[:-1], np.zeros_like(allowed_static))
        self._args = (
            arm, tower, static, pairs, margin, self_margin, no_static,
            MDH_ROWS, ARM_CAPSULES, clearances.packed, pstatic, clearances.tolerance, self.slack,
        )  # fmt: skip
        self.n_checks = 0

    def first_flag(self, qs: FloatArray, start: int = 0) -> int:
        """Index of the first row ``>= start`` of ``qs`` ``(n, 6)`` that the screen flags, or ``-1``.

        A row before it (from ``start``) is free for the exact checker; the flagged row may or may not be.
        """
        qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=np.float64)
        if qs.shape[-1] != 6:
            raise ConfigError(f"configurations must have 6 joints, got shape {qs.shape}")
        index, n = first_flag(qs, int(start), *self._args)
        self.n_checks += int(n)
        return int(index)
