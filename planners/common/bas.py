"""Beetle antennae search (BAS) agent, Eq. 3–9 of the seed paper (§3.2).

One update of a beetle at ``X_best`` aiming at ``X_target``:

1. ``DIR = r / ‖r‖`` with ``r`` uniform in [−1, 1]^n (Eq. 3, "rands(n, 1)" with the norm restored).
2. Antennae ``X_left = X_best + d·DIR``, ``X_right = X_best − d·DIR`` (Eq. 4–5).
3. ``F(X) = ‖X − X_target‖₂`` (Eq. 6–8).
4. ``X_new = X_best − δ·DIR·sign(F(X_left) − F(X_right))`` (Eq. 9): a step toward the antenna nearer
   the target.
5. ``X_new`` invalid (collision, or outside the bounds) → redraw DIR (up to ``max_redraws`` times);
   ``F(X_new) < F(X_best)`` → ``X_best = X_new``; otherwise the attenuation counter ``t`` grows.

Step and antenna spacing decay as ``δ = L_step·e^(−ηt)`` and ``d = d0·e^(−ηt)``. The seed uses one
symbol, ``d0 = L_step·e^(−ηt)``, for both; we keep a separate initial antenna spacing ``d0``
(default ``d0 = L_step``, which is the seed's reading exactly). ``t`` counts non-improving updates
("otherwise the step size is gradually reduced"), so a beetle keeps its full stride while it is
making progress and refines only when it stalls.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from towerbench.planners.common.tree import list_distance

from towerbench.planner import Deadline
from towerbench.types import FloatArray, State


class Beetle:
    """A BAS agent.

    Args:
        x0: Initial position (``X_best``).
        target: ``X_target``.
        L_step: Initial step length.
        eta: Attenuation coefficient η.
        d0: Initial antenna spacing (``None``: ``L_step``).
        lower: Lower bounds (positions are kept inside); ``None`` for none.
        upper: Upper bounds.
        max_redraws: Direction redraws after an invalid ``X_new`` before the update counts as a stall.
    """

    def __init__(
        self,
        x0: State,
        target: State,
        L_step: float,
        eta: float,
        d0: float | None = None,
        lower: FloatArray | None = None,
        upper: FloatArray | None = None,
        max_redraws: int = 10,
    ) -> None:
        self.x_best = np.asarray(x0, dtype=float).copy()
        self.target = np.asarray(target, dtype=float).copy()
        self._target = self.target.tolist()
        self.L_step = float(L_step)
        self.eta = float(eta)
        self.d0 = self.L_step if d0 is None else float(d0)
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.upper = None if upper is None else np.asarray(upper, dtype=float)
        self.max_redraws = int(max_redraws)
        self._bounds = None if self.lower is None else list(zip(self.lower.tolist(), self.upper.tolist(), strict=True))
        self.t = 0
        self.updates = 0
        self.f_best = self.F(self.x_best)

    def F(self, x: State) -> float:
        """Distance of ``x`` to the target (Eq. 6)."""
        return list_distance(np.asarray(x, dtype=float).tolist(), self._target)

    @property
    def step(self) -> float:
        """Current step δ = L_step·e^(−ηt)."""
        return self.L_step * math.exp(-self.eta * self.t)

    @property
    def spacing(self) -> float:
        """Current antenna spacing d = d0·e^(−ηt)."""
        return self.d0 * math.exp(-self.eta * self.t)

    def _in_bounds(self, x: State) -> bool:
        if self._bounds is None:
            return True
        values = x if isinstance(x, list) else np.asarray(x, dtype=float).tolist()  # update() passes a list
        return all(lo <= v <= hi for v, (lo, hi) in zip(values, self._bounds, strict=True))

    def update(
        self,
        rng: np.random.Generator,
        is_valid: Callable[[State], bool] | None = None,
        probes: list[FloatArray] | None = None,
        deadline: Deadline | None = None,
    ) -> bool:
        """One BAS update (Eq. 3–9).

        Args:
            rng: Random generator.
            is_valid: State validity test (the collision "trigger"); ``None`` treats all as free.
            probes: If given, the antenna points and ``X_new`` are appended (for visualization).
            deadline: Polled between direction redraws; at the deadline the update ends as a stall.

        Returns:
            Whether ``X_best`` improved.
        """
        self.updates += 1
        n = self.x_best.shape[0]
        step, spacing = self.step, self.spacing
        # Python floats for the few-coordinate arithmetic (numpy's per-call cost dominates at n <= 6);
        # the results equal numpy's elementwise ones (same operations, same order)
        best = self.x_best.tolist()
        for k in range(self.max_redraws + 1):
            if k > 0 and deadline is not None and deadline.expired():
                break  # the first draw always runs: the update's random stream does not depend on timing
            r = rng.uniform(-1.0, 1.0, n)
            norm = float(np.linalg.norm(r))
            if norm == 0.0:
                continue
            direction = (r / norm).tolist()
            x_left = [b + spacing * d for b, d in zip(best, direction, strict=True)]
            x_right = [b - spacing * d for b, d in zip(best, direction, strict=True)]
            df = list_distance(x_left, self._target) - list_distance(x_right, self._target)
            s = 1.0 if df > 0.0 else (-1.0 if df < 0.0 else 0.0)
            x_new = [b - step * d * s for b, d in zip(best, direction, strict=True)]
            if probes is not None:
                probes.extend((np.array(x_left), np.array(x_right), np.array(x_new)))
            if s == 0.0 or not self._in_bounds(x_new):
                continue
            x_arr = np.array(x_new)
            if is_valid is not None and not is_valid(x_arr):
                continue  # collision trigger: recompute the direction (Eq. 3)
            f_new = list_distance(x_new, self._target)
            if f_new < self.f_best:
                self.x_best = x_arr
                self.f_best = f_new
                return True
            break
        self.t += 1  # no improvement: attenuate
        return False
