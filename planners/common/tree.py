"""Array-backed search trees for the RRT* family.

A :class:`Tree` stores nodes, parents and costs-to-come in numpy arrays whose capacity doubles when
full, so nearest/near queries are one vectorized distance computation over ``x[:n]``. For the
multi-constraint objective (§3.3 of the seed paper) each node also carries cumulative sums over its
branch (root … node): ``sum_goal`` = Σ‖X(i) − X_target‖ and ``sum_manip`` = Σ C(q(i)), plus its
depth, so the position cost P and the mean manipulability M of any node are O(1).

Rewiring (:meth:`Tree.rewire`) only ever lowers a node's cost and shifts its whole subtree by the same
(non-positive) delta; depth and the cumulative sums of the subtree move by constant deltas too, so a
rewire costs one subtree walk plus vectorized updates.
"""

from __future__ import annotations

import math

import numpy as np

from towerbench.types import FloatArray, State

_INT = np.int64


class Tree:
    """A rooted tree with per-node cost, depth, joint vector and branch sums.

    Args:
        root: Root state, shape ``(dim,)``.
        target: The state this tree grows toward (the other tree's root); used for ``sum_goal``.
        capacity: Initial array capacity (doubles when exceeded).
        q_dim: Length of the cached joint vectors.
        root_q: Joint vector of the root (zeros if not tracked).
        root_manip: Manipulability of the root.
    """

    def __init__(
        self,
        root: State,
        target: State | None = None,
        capacity: int = 1024,
        q_dim: int = 6,
        root_q: FloatArray | None = None,
        root_manip: float = 0.0,
    ) -> None:
        root = np.asarray(root, dtype=float)
        self.dim = root.shape[0]
        self.q_dim = q_dim
        self.target = None if target is None else np.asarray(target, dtype=float)
        cap = max(16, int(capacity))
        self.x = np.empty((cap, self.dim))
        self.parent = np.full(cap, -1, dtype=_INT)
        self.cost = np.empty(cap)
        self.depth = np.zeros(cap, dtype=_INT)
        self.goal_dist = np.empty(cap)
        self.sum_goal = np.empty(cap)
        self.q = np.zeros((cap, q_dim))
        self.manip = np.zeros(cap)
        self.sum_manip = np.zeros(cap)
        self.children: list[list[int]] = []
        self.n = 0
        self._append(root, -1, 0.0, root_q, root_manip)

    # ------------------------------------------------------------------ storage
    def _grow(self) -> None:
        cap = 2 * len(self.cost)

        def grow(a: np.ndarray, fill: float | int = 0) -> np.ndarray:
            out = np.full((cap,) + a.shape[1:], fill, dtype=a.dtype)
            out[: self.n] = a[: self.n]
            return out

        self.x = grow(self.x)
        self.parent = grow(self.parent, -1)
        self.cost = grow(self.cost)
        self.depth = grow(self.depth)
        self.goal_dist = grow(self.goal_dist)
        self.sum_goal = grow(self.sum_goal)
        self.q = grow(self.q)
        self.manip = grow(self.manip)
        self.sum_manip = grow(self.sum_manip)

    def _append(self, x: State, parent: int, cost: float, q: FloatArray | None, manip: float) -> int:
        if self.n == len(self.cost):
            self._grow()
        i = self.n
        self.x[i] = x
        self.parent[i] = parent
        self.cost[i] = cost
        gd = 0.0 if self.target is None else list_distance(self.x[i].tolist(), self.target.tolist())
        self.goal_dist[i] = gd
        if q is not None:
            self.q[i] = q
        self.manip[i] = manip
        if parent < 0:
            self.depth[i] = 0
            self.sum_goal[i] = gd
            self.sum_manip[i] = manip
        else:
            self.depth[i] = self.depth[parent] + 1
            self.sum_goal[i] = self.sum_goal[parent] + gd
            self.sum_manip[i] = self.sum_manip[parent] + manip
            self.children[parent].append(i)
        self.children.append([])
        self.n += 1
        return i

    def add(self, x: State, parent: int, cost: float, q: FloatArray | None = None, manip: float = 0.0) -> int:
        """Append a node and return its index.

        Args:
            x: The state.
            parent: Index of its parent.
            cost: Its cost-to-come (parent's cost + edge length).
            q: Its joint vector (for the objective), if tracked.
            manip: Its manipulability C(q), if tracked.
        """
        return self._append(np.asarray(x, dtype=float), int(parent), float(cost), q, float(manip))

    # ------------------------------------------------------------------ views
    @property
    def nodes(self) -> FloatArray:
        """The ``(n, dim)`` node states (a view)."""
        return self.x[: self.n]

    @property
    def parents(self) -> np.ndarray:
        """The ``(n,)`` parent indices (root: -1) (a view)."""
        return self.parent[: self.n]

    @property
    def costs(self) -> FloatArray:
        """The ``(n,)`` costs-to-come (a view)."""
        return self.cost[: self.n]

    def __len__(self) -> int:
        return self.n

    # ------------------------------------------------------------------ queries
    def sq_dists(self, x: State) -> FloatArray:
        """Squared Euclidean distances from every node to ``x``."""
        d = self.x[: self.n] - x
        return np.einsum("ij,ij->i", d, d)

    def nearest(self, x: State, sq: FloatArray | None = None) -> int:
        """Index of the node nearest to ``x`` (lowest index on ties)."""
        sq = self.sq_dists(x) if sq is None else sq
        return int(np.argmin(sq))

    def near(self, x: State, radius: float, sq: FloatArray | None = None) -> np.ndarray:
        """Indices of nodes within ``radius`` of ``x`` (ascending)."""
        sq = self.sq_dists(x) if sq is None else sq
        return np.flatnonzero(sq <= radius * radius)

    def k_nearest(self, x: State, k: int, sq: FloatArray | None = None) -> np.ndarray:
        """Indices of the ``k`` nodes nearest to ``x`` (all if ``k <= 0`` or ``k >= n``), ascending."""
        sq = self.sq_dists(x) if sq is None else sq
        if k <= 0 or k >= self.n:
            return np.arange(self.n)
        return np.sort(np.argpartition(sq, k - 1)[:k])

    def path_indices(self, i: int) -> list[int]:
        """Node indices from the root to ``i``."""
        out = []
        while i >= 0:
            out.append(int(i))
            i = int(self.parent[i])
        return out[::-1]

    def path(self, i: int) -> FloatArray:
        """States from the root to node ``i``, shape ``(k, dim)``."""
        return self.x[self.path_indices(i)].copy()

    def subtree(self, i: int) -> list[int]:
        """Indices of ``i`` and all its descendants (breadth first)."""
        out = [i]
        k = 0
        while k < len(out):
            out.extend(self.children[out[k]])
            k += 1
        return out

    # ------------------------------------------------------------------ updates
    def rewire(self, i: int, new_parent: int, new_cost: float) -> None:
        """Re-parent node ``i`` to ``new_parent`` with cost-to-come ``new_cost``.

        The subtree's costs move by ``new_cost - cost[i]`` (≤ 0: rewiring never raises a cost; a larger
        ``new_cost`` is clamped to the old one), depths and branch sums by their constant deltas.
        """
        old_parent = int(self.parent[i])
        delta = min(0.0, float(new_cost) - float(self.cost[i]))
        if old_parent >= 0:
            self.children[old_parent].remove(i)
        self.children[new_parent].append(i)
        self.parent[i] = new_parent
        d_depth = int(self.depth[new_parent]) + 1 - int(self.depth[i])
        d_goal = float(self.sum_goal[new_parent]) + float(self.goal_dist[i]) - float(self.sum_goal[i])
        d_manip = float(self.sum_manip[new_parent]) + float(self.manip[i]) - float(self.sum_manip[i])
        sub = self.subtree(i) if self.children[i] else [i]
        idx = np.asarray(sub, dtype=_INT)
        self.cost[idx] += delta
        self.depth[idx] += d_depth
        self.sum_goal[idx] += d_goal
        self.sum_manip[idx] += d_manip

    def compact(self, keep: np.ndarray) -> np.ndarray:
        """Drop nodes where ``keep`` is False, and every descendant of a dropped node; the root stays.

        Returns:
            ``old_to_new`` index map (-1 for dropped nodes).
        """
        keep = np.asarray(keep, dtype=bool)[: self.n].copy()
        keep[0] = True
        par_all = np.maximum(self.parent[: self.n], 0)
        while True:  # close under ancestors: a node whose parent goes, goes (converges in depth steps)
            closed = keep & keep[par_all]
            if np.array_equal(closed, keep):
                break
            keep = closed
        old = np.flatnonzero(keep)
        old_to_new = np.full(self.n, -1, dtype=_INT)
        old_to_new[old] = np.arange(len(old))
        m = len(old)
        par = self.parent[old]
        new_par = np.where(par >= 0, old_to_new[np.maximum(par, 0)], -1)
        for name in ("x", "cost", "depth", "goal_dist", "sum_goal", "q", "manip", "sum_manip"):
            a = getattr(self, name)
            a[:m] = a[old]
        self.parent[:m] = new_par
        self.parent[m:] = -1
        self.n = m
        children: list[list[int]] = [[] for _ in range(m)]
        for c in range(1, m):
            children[int(new_par[c])].append(c)
        self.children = children
        return old_to_new


def list_distance(x: list[float], target: list[float]) -> float:
    """Euclidean distance of two coordinate lists, summed in order (numpy's order for short vectors).

    For the few coordinates of a state, Python floats beat numpy's per-call cost; the value equals
    ``np.sqrt(np.sum((x - target) ** 2))`` (same operations in the same order).
    """
    s = 0.0
    for a, b in zip(x, target, strict=True):
        d = a - b
        s += d * d
    return math.sqrt(s)
