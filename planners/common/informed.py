"""The n-dimensional informed (prolate hyperspheroid) sampler of Informed RRT* (§3.4 of the seed).

The informed set of a path-length problem with foci ``start`` and ``goal`` and current best cost
``c_best`` (the seed's "c_max") is the ellipsoid {x : ‖x − start‖ + ‖x − goal‖ ≤ c_best}. A uniform
sample of it is ``x = C · L · x_ball + centre`` with ``x_ball`` uniform in the unit n-ball,
``L = diag(c_best/2, √(c_best² − c_min²)/2, …)``, ``c_min = ‖goal − start‖`` and ``C`` the rotation
taking e1 onto the start→goal direction a1, computed (as in the seed, after Gammell et al. 2014) by
the Kabsch construction: SVD of ``a1 · e1ᵀ`` = U Σ Vᵀ, ``C = U · diag(1, …, 1, det U · det V) · Vᵀ``.

Within planning bounds the sampler picks whichever is cheaper, as OMPL's direct informed sampler
does: sample the ellipsoid and reject points outside the bounds, or (when the ellipsoid is bigger
than the box) sample the box and reject points outside the ellipsoid. Both give the uniform
distribution on ellipsoid ∩ box.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from towerbench.planner import Deadline
from towerbench.types import BoolArray, FloatArray, State


def unit_ball_volume(n: int) -> float:
    """Volume ζ_n of the unit n-ball."""
    return math.pi ** (n / 2) / math.gamma(n / 2 + 1)


def sample_unit_ball(n: int, rng: np.random.Generator, size: int | None = None) -> FloatArray:
    """Rejection-free uniform samples of the unit n-ball: a Gaussian direction times ``u^(1/n)``.

    Args:
        n: Dimension.
        rng: Random generator.
        size: Number of samples (``None``: one sample of shape ``(n,)``).
    """
    m = 1 if size is None else int(size)
    g = rng.standard_normal((m, n))
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    norm[norm == 0.0] = 1.0
    r = rng.random((m, 1)) ** (1.0 / n)
    out = g / norm * r
    return out[0] if size is None else out


def rotation_to_world(start: State, goal: State) -> FloatArray:
    """Rotation ``C`` with ``C @ e1 = (goal − start)/‖goal − start‖`` (Kabsch / SVD construction).

    For ``start == goal`` the identity is returned.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    n = start.shape[0]
    d = goal - start
    c_min = float(np.linalg.norm(d))
    if c_min == 0.0:
        return np.eye(n)
    a1 = d / c_min
    m = np.outer(a1, np.eye(n)[0])
    u, _, vt = np.linalg.svd(m)
    w = np.ones(n)
    w[-1] = np.linalg.det(u) * np.linalg.det(vt)
    return u @ np.diag(w) @ vt


class InformedSampler:
    """Uniform sampler of the informed set of a path-length problem.

    Args:
        start: First focus.
        goal: Second focus.
        lower: Lower bounds of the planning space (``None``: unbounded).
        upper: Upper bounds.
        max_tries: Rejection attempts before giving up on a sample (returns the last candidate clipped
            into the bounds; with a sane ellipsoid this never happens).
        deadline: Polled between rejection attempts; at the deadline the last candidate is returned as
            after ``max_tries`` (``None``: never expires).
    """

    def __init__(
        self,
        start: State,
        goal: State,
        lower: FloatArray | None = None,
        upper: FloatArray | None = None,
        max_tries: int = 1000,
        deadline: Deadline | None = None,
    ) -> None:
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.dim = self.start.shape[0]
        self.center = 0.5 * (self.start + self.goal)
        self.c_min = float(np.linalg.norm(self.goal - self.start))
        self.rotation = rotation_to_world(self.start, self.goal)
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.upper = None if upper is None else np.asarray(upper, dtype=float)
        self.max_tries = max_tries
        self.deadline = deadline
        self._box_volume = math.inf if self.lower is None else float(np.prod(self.upper - self.lower))

    def radii(self, c_best: float) -> FloatArray:
        """Semi-axes ``diag(L)`` of the ellipsoid for cost ``c_best``."""
        c_best = max(float(c_best), self.c_min)
        r = np.full(self.dim, math.sqrt(max(c_best**2 - self.c_min**2, 0.0)) / 2.0)
        r[0] = c_best / 2.0
        return r

    def volume(self, c_best: float) -> float:
        """Volume of the informed ellipsoid."""
        return float(np.prod(self.radii(c_best))) * unit_ball_volume(self.dim)

    def in_ellipsoid(self, xs: FloatArray, c_best: float) -> BoolArray:
        """Whether each row of ``xs`` lies in the informed set (focal-distance sum ≤ ``c_best``)."""
        xs = np.atleast_2d(np.asarray(xs, dtype=float))
        f = np.linalg.norm(xs - self.start, axis=1) + np.linalg.norm(xs - self.goal, axis=1)
        return f <= c_best * (1.0 + 1e-12)

    def _in_box(self, xs: FloatArray) -> BoolArray:
        if self.lower is None:
            return np.ones(len(xs), dtype=bool)
        return np.all((xs >= self.lower) & (xs <= self.upper), axis=1)

    def sample_ellipsoid(self, c_best: float, rng: np.random.Generator, size: int) -> FloatArray:
        """``size`` uniform samples of the whole ellipsoid (ignoring the bounds), shape ``(size, dim)``."""
        ball = sample_unit_ball(self.dim, rng, size)
        return (ball * self.radii(c_best)) @ self.rotation.T + self.center

    def sample(self, c_best: float, rng: np.random.Generator) -> State:
        """One uniform sample of ellipsoid ∩ bounds (or of the bounds when ``c_best`` is infinite)."""
        if not math.isfinite(c_best):
            return rng.uniform(self.lower, self.upper)
        box_first = self.volume(c_best) > self._box_volume
        x = self.center
        for k in range(self.max_tries):
            if k > 0 and self.deadline is not None and self.deadline.expired():
                break
            if box_first:
                x = rng.uniform(self.lower, self.upper)
                if self.in_ellipsoid(x, c_best)[0]:
                    return x
            else:
                x = self.sample_ellipsoid(c_best, rng, 1)[0]
                if self._in_box(x[None])[0]:
                    return x
        return x if self.lower is None else np.clip(x, self.lower, self.upper)

    def describe(self, c_best: float) -> dict[str, Any]:
        """The ellipsoid as a JSON-friendly dict (centre, rotation, radii, c_best, c_min)."""
        return {
            "center": self.center.copy(),
            "rotation": self.rotation.copy(),
            "radii": self.radii(c_best),
            "c_best": float(c_best),
            "c_min": self.c_min,
        }


def prunable(
    nodes: FloatArray, cost_to_come: FloatArray, other_focus: State, c_best: float, tol: float = 1e-9
) -> BoolArray:
    """Nodes that cannot lie on a path better than ``c_best`` through their current branch.

    A node is prunable when ``g(x) + ‖x − other_focus‖ > c_best``. By the triangle inequality a child's
    ``g + h`` is never below its parent's, so the prunable set is closed under descendants and the
    kept set is closed under ancestors (what :meth:`Tree.compact` needs).

    Args:
        nodes: ``(n, dim)`` states.
        cost_to_come: ``(n,)`` costs from the tree's root.
        other_focus: The other end of the query (the goal for a start tree).
        c_best: Current best solution cost.
        tol: Relative tolerance protecting the nodes of the best path from rounding.
    """
    h = np.linalg.norm(np.asarray(nodes) - np.asarray(other_focus), axis=1)
    return np.asarray(cost_to_come) + h > c_best * (1.0 + tol)
