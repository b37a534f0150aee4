"""A* on a 3-D grid in task space (the seed's "A*" baseline).

The grid spans the planning bounds at ``resolution`` (vertices ``lower + i·resolution``) with
26-connectivity and the Euclidean edge cost and heuristic (consistent, so the search is optimal on the
grid graph). Collision checking is lazy: a vertex's validity and the motion from its parent are only
checked when it is popped; a popped entry whose edge is invalid is dropped, and the vertex may still be
reached through another parent. The start connects to the grid vertices within ``connect_radius``
(default: one cell diagonal) and any vertex within ``connect_radius`` of the goal connects to the
goal, both by straight motions checked lazily the same way. Ties are broken by insertion order, so
the search is deterministic (it uses no randomness).

Outcomes: ``exact`` with the grid path; ``no_path`` when the open list runs empty (every vertex reachable
from the start was expanded: there is no path at this resolution, a proof, not a timeout); ``timeout``
when the deadline or the iteration cap stops the search first.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Any, ClassVar

import numpy as np
from towerbench.planners.common.paths import path_length

from towerbench.errors import ConfigError
from towerbench.planner import Deadline, Param, Planner, PlanResult, Status
from towerbench.problem_api import ProblemAPI
from towerbench.types import FloatArray, ProgressCallback

_OFFSETS = np.array([o for o in itertools.product((-1, 0, 1), repeat=3) if any(o)], dtype=np.int64)
_OFFSET_LEN = np.linalg.norm(_OFFSETS, axis=1)
#: Largest grid searched (2 bytes of state per vertex: 400 MB); a finer resolution is a config error.
MAX_GRID_VERTICES = 200_000_000


class AStarGrid(Planner):
    """Lazy A* over a 26-connected task-space grid."""

    name: ClassVar[str] = "a_star"
    #: Task space only: the grid is 3-D. In ``task_free`` a 5-D grid (position and the two tilt coordinates)
    #: would multiply the vertices by the tilt levels squared and the neighbours from 26 to 242.
    spaces: ClassVar[tuple[str, ...]] = ("task",)
    defaults: ClassVar[dict[str, Any]] = {
        "resolution": 0.02,
        "connect_radius": None,
        "heuristic_weight": 1.0,
    }
    params_spec: ClassVar[dict[str, Param]] = {
        "resolution": Param(float, low=0.0, low_inclusive=False, doc="grid spacing (m)"),
        "connect_radius": Param(
            float, low=0.0, low_inclusive=False, nullable=True, doc="start/goal join radius; null = one cell diagonal"
        ),
        "heuristic_weight": Param(float, low=0.0, doc="weight of the heuristic (1 = optimal, 0 = Dijkstra)"),
    }

    def _solve(
        self,
        problem: ProblemAPI,
        deadline: Deadline,
        rng: np.random.Generator,
        progress: ProgressCallback | None,
    ) -> PlanResult:
        budget = deadline.budget
        h_res = float(self.params["resolution"])
        radius = (
            h_res * math.sqrt(3.0) if self.params["connect_radius"] is None else float(self.params["connect_radius"])
        )
        w = float(self.params["heuristic_weight"])
        lower = np.asarray(problem.lower, dtype=float)
        upper = np.asarray(problem.upper, dtype=float)
        start = np.asarray(problem.start, dtype=float)
        goal = np.asarray(problem.goal, dtype=float)
        shape_f = np.floor((upper - lower) / h_res + 1e-9) + 1.0  # in floats: a tiny resolution must not overflow
        if float(np.prod(shape_f)) > MAX_GRID_VERTICES:
            raise ConfigError(
                f"planner {self.name}: parameter resolution={h_res!r} gives a grid of {np.prod(shape_f):.3g} "
                f"vertices over these bounds; the limit is {MAX_GRID_VERTICES:.3g}"
            )
        shape = shape_f.astype(np.int64)
        n_cells = int(np.prod(shape))
        strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        start_id, goal_id = n_cells, n_cells + 1  # the two off-grid vertices

        def coords(v: int) -> FloatArray:
            if v == start_id:
                return start
            if v == goal_id:
                return goal
            return lower + _ijk(v, strides, shape) * h_res

        def h(x: FloatArray) -> float:
            return w * float(math.dist(x, goal))

        def near_vertices(x: FloatArray) -> list[tuple[int, float]]:
            lo = np.maximum(np.ceil((x - radius - lower) / h_res - 1e-9), 0).astype(np.int64)
            hi = np.minimum(np.floor((x + radius - lower) / h_res + 1e-9), shape - 1).astype(np.int64)
            if np.any(hi < lo):
                return []
            grids = np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)], indexing="ij")
            ijk = np.stack([g.ravel() for g in grids], axis=1)
            d = np.linalg.norm(lower + ijk * h_res - x, axis=1)
            sel = d <= radius + 1e-12
            ids = ijk[sel] @ strides
            return list(zip(ids.tolist(), d[sel].tolist(), strict=True))

        goal_near = {v for v, _ in near_vertices(goal)}
        valid = np.zeros(n_cells, dtype=np.int8)  # 0 unknown, 1 valid, -1 invalid
        closed = np.zeros(n_cells + 2, dtype=bool)
        parent: dict[int, int] = {}
        counter = itertools.count()
        heap: list[tuple[float, int, float, int, int]] = []  # (f, tie, g, vertex, parent)

        def push(v: int, g: float, par: int, x: FloatArray) -> None:
            if not closed[v]:
                heapq.heappush(heap, (g + h(x), next(counter), g, v, par))

        push(start_id, 0.0, -1, start)
        expansions = 0
        found = False
        stopped = False  # by the deadline or the iteration cap (not by an exhausted grid)
        while heap:
            if (budget.max_iterations is not None and expansions >= budget.max_iterations) or deadline.expired():
                stopped = True
                break
            _, _, g, v, par = heapq.heappop(heap)
            if closed[v]:
                continue
            x = coords(v)
            if v < n_cells:
                if valid[v] == 0:
                    valid[v] = 1 if problem.is_valid(x) else -1
                if valid[v] < 0:
                    closed[v] = True
                    continue
            if par >= 0 and not problem.is_motion_valid(coords(par), x):
                continue  # lazy edge failed: v may still come through another parent
            closed[v] = True
            parent[v] = par
            expansions += 1
            if v == goal_id:
                found = True
                break
            if v == start_id:
                nb = near_vertices(start)
                ids = np.array([u for u, _ in nb], dtype=np.int64)
                cs = np.array([c for _, c in nb])
            else:
                ijk = _ijk(v, strides, shape) + _OFFSETS
                inside = np.all((ijk >= 0) & (ijk < shape), axis=1)
                ids = ijk[inside] @ strides
                cs = _OFFSET_LEN[inside] * h_res
            # only unexpanded, not known-invalid vertices (entries are not pruned by g: with lazy edges a
            # costlier entry is the fallback when the cheapest one's edge turns out invalid)
            keep = ~closed[ids] & (valid[ids] >= 0)
            ids, cs = ids[keep], cs[keep]
            ijk_u = np.stack([ids // strides[0], (ids // strides[1]) % shape[1], ids % shape[2]], axis=1)
            xs = lower + ijk_u * h_res
            gs = g + cs
            fs = gs + w * np.linalg.norm(xs - goal, axis=1)
            for u, gu, fu in zip(ids.tolist(), gs.tolist(), fs.tolist(), strict=True):
                heapq.heappush(heap, (fu, next(counter), gu, u, v))
            if v == start_id and math.dist(start, goal) <= radius:
                push(goal_id, g + math.dist(start, goal), v, goal)
            elif v in goal_near:
                push(goal_id, g + math.dist(x, goal), v, goal)

        result = PlanResult(
            success=False,
            status=Status.TIMEOUT if stopped else Status.NO_PATH,
            iterations=expansions,
            tree_sizes=[int(closed.sum())],
            extra={
                "grid_shape": tuple(int(s) for s in shape),
                "resolution": h_res,
            },
        )
        if found:
            ids = [goal_id]
            while parent[ids[-1]] >= 0:
                ids.append(parent[ids[-1]])
            path = np.array([coords(i) for i in reversed(ids)])
            result.status = Status.EXACT
            result.success = True
            result.path = path
            result.cost = path_length(path)
            result.first_solution_time_s = deadline.elapsed()
            result.progress = [(result.first_solution_time_s, result.cost)]
            if progress is not None:
                progress(result.first_solution_time_s, result.cost)
        return result


def _ijk(v: int, strides: np.ndarray, shape: np.ndarray) -> np.ndarray:
    return np.array([v // strides[0], (v // strides[1]) % shape[1], v % shape[2]])
