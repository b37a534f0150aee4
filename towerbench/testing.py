"""A pure-numpy planning problem for unit tests of planners (no PyBullet, no tower).

An axis-aligned box world in ``dim`` dimensions implementing :class:`towerbench.problem_api.ProblemAPI`.
``to_joints`` maps a state to a fake 6-vector and ``manipulability`` is a smooth positive function, so
planners that use the multi-constraint objective can run on it.
"""

from __future__ import annotations

import numpy as np

from towerbench.types import BoolArray, FloatArray, State


class ToyProblem:
    """Box obstacles in a unit-ish hypercube.

    Args:
        dim: Dimension of the space.
        start: Start state.
        goal: Goal state.
        boxes: ``(k, 2, dim)`` array of (lower, upper) corners of obstacles.
        lower: Lower bounds (default zeros).
        upper: Upper bounds (default ones).
        resolution: Motion-check step.
        space: Reported space name.
    """

    def __init__(
        self,
        dim: int = 3,
        start: FloatArray | None = None,
        goal: FloatArray | None = None,
        boxes: FloatArray | None = None,
        lower: FloatArray | None = None,
        upper: FloatArray | None = None,
        resolution: float = 0.005,
        space: str = "task",
    ) -> None:
        self.dim = dim
        self.space = space
        self.lower = np.zeros(dim) if lower is None else np.asarray(lower, float)
        self.upper = np.ones(dim) if upper is None else np.asarray(upper, float)
        self.start = np.full(dim, 0.1) if start is None else np.asarray(start, float)
        self.goal = np.full(dim, 0.9) if goal is None else np.asarray(goal, float)
        self.boxes = np.zeros((0, 2, dim)) if boxes is None else np.asarray(boxes, float)
        self.resolution = resolution
        self.n_collision_checks = 0
        self.n_motion_checks = 0

    @classmethod
    def wall(cls, dim: int = 3, gap: float = 0.15) -> ToyProblem:
        """A wall at x0 = 0.5 with a square hole of side ``gap`` near the upper corner."""
        lo = np.zeros(dim)
        hi = np.ones(dim)
        w_lo, w_hi = lo.copy(), hi.copy()
        w_lo[0], w_hi[0] = 0.45, 0.55
        # the wall is two slabs leaving a hole at x1 in [0.8 - gap, 0.8]
        a_lo, a_hi = w_lo.copy(), w_hi.copy()
        a_hi[1] = 0.8 - gap
        b_lo, b_hi = w_lo.copy(), w_hi.copy()
        b_lo[1] = 0.8
        boxes = np.stack([np.stack([a_lo, a_hi]), np.stack([b_lo, b_hi])])
        start = np.full(dim, 0.5)
        start[0] = 0.1
        goal = np.full(dim, 0.5)
        goal[0] = 0.9
        return cls(dim, start, goal, boxes)

    def _free(self, xs: FloatArray) -> BoolArray:
        xs = np.atleast_2d(xs)
        inb = np.all((xs >= self.lower) & (xs <= self.upper), axis=1)
        if len(self.boxes) == 0:
            return inb
        inside = np.all((xs[:, None, :] >= self.boxes[None, :, 0]) & (xs[:, None, :] <= self.boxes[None, :, 1]), axis=2)
        return inb & ~inside.any(axis=1)

    def is_valid(self, x: State) -> bool:
        self.n_collision_checks += 1
        return bool(self._free(np.asarray(x, float))[0])

    def is_valid_batch(self, xs: FloatArray) -> BoolArray:
        xs = np.atleast_2d(np.asarray(xs, float))
        self.n_collision_checks += len(xs)
        return self._free(xs)

    def _edge_points(self, a: State, b: State) -> FloatArray:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.resolution)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return a + t * (b - a)

    def is_motion_valid(self, a: State, b: State) -> bool:
        self.n_motion_checks += 1
        pts = self._edge_points(np.asarray(a, float), np.asarray(b, float))
        self.n_collision_checks += len(pts)
        return bool(self._free(pts).all())

    def is_motion_valid_batch(self, a: FloatArray, b: FloatArray) -> BoolArray:
        return np.array([self.is_motion_valid(x, y) for x, y in zip(np.atleast_2d(a), np.atleast_2d(b), strict=False)])

    def distance(self, a: State, b: State) -> float:
        return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))

    def sample(self, rng: np.random.Generator) -> State:
        return rng.uniform(self.lower, self.upper)

    def to_joints(self, x: State) -> FloatArray | None:
        q = np.zeros(6)
        q[: min(6, self.dim)] = np.asarray(x)[:6]
        return q

    def ee_position(self, x: State) -> FloatArray:
        p = np.zeros(3)
        p[: min(3, self.dim)] = np.asarray(x)[:3]
        return p

    def manipulability(self, q: FloatArray) -> float:
        # smooth, positive, maximal at the centre of the box: stands in for a robot's manipulability
        return float(np.exp(-np.sum((np.asarray(q)[:3] - 0.5) ** 2)))

    @property
    def manipulability_max(self) -> float:
        return 1.0

    def clearance(self, x: State) -> float:
        x = np.asarray(x, float)
        if len(self.boxes) == 0:
            return 1.0
        d = np.maximum(self.boxes[:, 0] - x, x - self.boxes[:, 1])
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(d.max(axis=1), 0.0)
        return float((outside + inside).min())

    def dense_check(self, path: FloatArray) -> tuple[bool, int]:
        path = np.atleast_2d(np.asarray(path, float))
        if not self._free(path[:1])[0]:
            return False, 0
        for i in range(len(path) - 1):
            pts = self._edge_points(path[i], path[i + 1])
            if not self._free(pts).all():
                return False, i
        return True, -1
