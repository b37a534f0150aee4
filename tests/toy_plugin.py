"""The throw-away plugin distribution the benchmark-runner tests install: toy planners and a toy problem source.

It is written into a temporary directory as a module plus a ``*.dist-info`` with entry points in the
``towerbench.planners`` and ``towerbench.problems`` groups, as a third party would ship it (fixtures in
``conftest.py``).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

PLUGIN = textwrap.dedent(
    '''
    """A toy planner plugin and problem source for towerbench's benchmark-runner tests."""
    import numpy as np

    from towerbench.errors import InvalidStateError
    from towerbench.planner import Planner, PlanResult, Status
    from towerbench.testing import ToyProblem


    def _length(path):
        return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


    class ToyLine(Planner):
        """Straight line, else one random waypoint drawn from the trial's rng."""

        name = "toy_line"
        defaults = {"samples": 4000}

        def _solve(self, problem, budget, rng, progress):
            s, g = problem.start, problem.goal
            if problem.is_motion_valid(s, g):
                path = np.stack([s, g])
                c = _length(path)
                return PlanResult(True, Status.EXACT, path=path, iterations=1, tree_sizes=[2],
                                  progress=[(0.0, c)], cost=c, first_solution_time_s=0.0)
            n = budget.max_iterations or self.params["samples"]
            for i in range(n):
                x = problem.sample(rng)
                if problem.is_valid(x) and problem.is_motion_valid(s, x) and problem.is_motion_valid(x, g):
                    path = np.stack([s, x, g])
                    t = 1e-3 * (i + 1)
                    if progress is not None:
                        progress(t, _length(path))
                    c = _length(path)
                    return PlanResult(True, Status.EXACT, path=path, iterations=i + 1, tree_sizes=[i + 1, 1],
                                      progress=[(t, c)], cost=c, first_solution_time_s=t)
            return PlanResult(False, Status.TIMEOUT, iterations=n, tree_sizes=[n, 1])


    class ToyCrash(Planner):
        name = "toy_crash"

        def _solve(self, problem, budget, rng, progress):
            raise RuntimeError("boom")


    class ToySource:
        """Query 0: free; 1: a wall with a hole; 2: the start inside a box (invalid)."""

        def __init__(self, spec):
            self.region = spec.region

        def query_names(self):
            return ["free", "wall", "blocked"]

        def problem(self, query):
            if query == 0:
                p = ToyProblem(dim=3)
            elif query == 1:
                p = ToyProblem.wall(3, gap=0.25)
            else:
                p = ToyProblem(3, boxes=np.array([[[0.0, 0.0, 0.0], [0.2, 0.2, 0.2]]]))
            if not p.is_valid(p.start):
                raise InvalidStateError("start", "collision", "inside a toy box")
            return p

        def metrics(self, problem, path):
            dq = np.diff(path, axis=0)
            return {"cost_cm": 100.0 * _length(path), "joint_length_rad": _length(path),
                    "smoothness": float((dq ** 2).sum()), "min_manipulability": 0.5,
                    "mean_manipulability": 0.75, "min_clearance_m": min(problem.clearance(x) for x in path),
                    "joint_path": path.tolist(), "ee_path": path.tolist()}

        def close(self):
            pass


    def toy_problems(spec):
        return ToySource(spec)
    '''
)
ENTRY_POINTS = (
    "[towerbench.planners]\ntoy_line = tb_toy_plugin:ToyLine\ntoy_crash = tb_toy_plugin:ToyCrash\n"
    "[towerbench.problems]\ntoy = tb_toy_plugin:toy_problems\n"
)
FACTORY = "problem_factory=toy"


def write_plugin(directory: Path) -> Path:
    """Write the plugin module and its dist-info into ``directory``; returns it."""
    (directory / "tb_toy_plugin.py").write_text(PLUGIN)
    info = directory / "tb_toy_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tb-toy-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return directory
