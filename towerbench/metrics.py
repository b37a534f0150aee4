"""Path metrics shared by the benchmark, the env and the docs (SI units)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from towerbench.problem import PlanningProblem
from towerbench.types import FloatArray


@dataclass(frozen=True)
class PathMetrics:
    """Quality measures of one path.

    Attributes:
        cost_cm: Tool-tip path length in centimetres (the paper's "Cost"), measured along the densely
            interpolated motion (exact for task-space polylines, the swept curve for joint paths).
        joint_length_rad: Euclidean joint-space length of the waypoint path (rad).
        smoothness: Σ over waypoint steps of the squared joint-angle changes (rad²; the paper's R).
        min_manipulability: Minimum Yoshikawa manipulability along the dense path.
        mean_manipulability: Mean manipulability along the dense path.
        min_clearance_m: Minimum arm–tower distance at the path waypoints and dense samples (m).
        joint_path: Joint vectors at the waypoints (rad).
        ee_path: Tool-tip world positions at the waypoints (m).
    """

    cost_cm: float
    joint_length_rad: float
    smoothness: float
    min_manipulability: float
    mean_manipulability: float
    min_clearance_m: float
    joint_path: list[list[float]]
    ee_path: list[list[float]]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def path_metrics(problem: PlanningProblem, path: FloatArray, clearance_samples: int = 50) -> PathMetrics:
    """Compute :class:`PathMetrics` for a planning-space ``path`` of ``problem``.

    Args:
        problem: The problem the path solves.
        path: ``(n, dim)`` planning-space waypoints.
        clearance_samples: How many dense configurations to measure clearance at (evenly spaced).
    """
    path = np.atleast_2d(np.asarray(path, float))
    joints = problem.to_joints_batch(path)
    dense = problem.path_joints(path, max_sweep=0.01)
    ee_dense = problem.world.ee_position(dense)
    cost_m = float(np.linalg.norm(np.diff(ee_dense, axis=0), axis=1).sum())
    dq = np.diff(joints, axis=0)
    manip = problem.manipulability_batch(dense)
    idx = np.unique(np.linspace(0, len(dense) - 1, min(clearance_samples, len(dense))).astype(int))
    clear = min(problem.world.clearance(dense[i]) for i in idx)
    return PathMetrics(
        cost_cm=100.0 * cost_m,
        joint_length_rad=float(np.linalg.norm(dq, axis=1).sum()),
        smoothness=float((dq**2).sum()),
        min_manipulability=float(manip.min()),
        mean_manipulability=float(manip.mean()),
        min_clearance_m=float(clear),
        joint_path=joints.tolist(),
        ee_path=problem.world.ee_position(joints).tolist(),
    )
