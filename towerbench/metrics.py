"""Path metrics shared by the benchmark, the env and the docs (SI units), and the executable trajectory.

A planner returns waypoints; what a robot controller (or an outside validator) executes is a joint list with
*linear interpolation between rows*. :func:`joint_trajectory` gives that list: the configurations the motion
check validated, at the problem's resolution, such that linear joint interpolation between consecutive rows
moves no arm point more than the problem's ``max_sweep`` from a checked configuration:

* joint space: each straight joint segment subdivided so that the global sweep bound
  ``Σ_i r_i |Δq_i| <= max_sweep`` holds per step — the interpolation *is* the checked motion;
* task space: the IK samples along each straight tool segment (:meth:`PlanningProblem.edge_joints`), which
  the motion check refines until the chord-and-curvature bound of :mod:`towerbench.robot.sweep` — a bound on
  arm-point displacement *for the linear joint step between two samples* — is at most ``max_sweep``. So the
  linear joint interpolation between consecutive rows sweeps the same swept-volume tolerance as the motion
  check itself; no further subdivision is needed (the tests re-check it with the exact checker).

Interpolating only the waypoints (``joint_path``) linearly is *not* the checked motion in task space: it
leaves the straight tool line and can collide.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from towerbench import robot as rb
from towerbench.problem import PlanningProblem
from towerbench.types import FloatArray

#: Fraction of the joint velocity limits of the constant-speed timing (:func:`constant_speed_times`).
CONSTANT_SPEED_FRACTION = 0.5
#: ``joint_trajectory_timing`` values: the constant-speed timing and the execution's TOPP-RA profile.
TIMING_CONSTANT_SPEED = "constant_speed"
TIMING_TOPPRA = "toppra"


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
        joint_trajectory: The executable dense joint path (rad): linear interpolation between rows is the
            checked motion (:func:`joint_trajectory`).
        joint_trajectory_t: Time (s) of each ``joint_trajectory`` row (:func:`constant_speed_times` here;
            the TOPP-RA times replace it where the trial was executed).
        joint_trajectory_timing: :data:`TIMING_CONSTANT_SPEED` or :data:`TIMING_TOPPRA`.
    """

    cost_cm: float
    joint_length_rad: float
    smoothness: float
    min_manipulability: float
    mean_manipulability: float
    min_clearance_m: float
    joint_path: list[list[float]]
    ee_path: list[list[float]]
    joint_trajectory: list[list[float]] = field(default_factory=list)
    joint_trajectory_t: list[float] = field(default_factory=list)
    joint_trajectory_timing: str = TIMING_CONSTANT_SPEED

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def joint_trajectory(problem: PlanningProblem, path: FloatArray) -> FloatArray:
    """The executable dense joint path of planning-space waypoints ``path`` at the problem's resolution.

    Rows are the configurations the motion check validates along every edge (``problem.path_joints`` at
    ``problem.max_sweep``); see the module docstring for why linear interpolation between them is the
    checked motion.

    Raises:
        InvalidStateError: A task-space segment has no continuous IK (it could not have been checked).
    """
    return problem.path_joints(np.atleast_2d(np.asarray(path, float)))


def constant_speed_times(joints: FloatArray, fraction: float = CONSTANT_SPEED_FRACTION) -> FloatArray:
    """Times (s) of the rows of a joint path moved at constant joint speed between rows.

    Each step takes the time the slowest joint needs at ``fraction`` of its velocity limit
    (``max_i |Δq_i| / (fraction · VELOCITY_LIMITS_i)``); accelerations are not bounded (a visualisation and
    replay timing, not a dynamic one — execution uses TOPP-RA). A path of another dimension than the arm's
    (a plugin's toy problem) is timed at 1 rad/s per joint.
    """
    joints = np.atleast_2d(np.asarray(joints, float))
    if len(joints) < 2:
        return np.zeros(len(joints))
    limits = rb.VELOCITY_LIMITS if joints.shape[1] == len(rb.VELOCITY_LIMITS) else np.ones(joints.shape[1])
    dt = (np.abs(np.diff(joints, axis=0)) / (fraction * limits)).max(axis=1)
    return np.r_[0.0, np.cumsum(dt)]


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
    traj = joint_trajectory(problem, path)
    return PathMetrics(
        cost_cm=100.0 * cost_m,
        joint_length_rad=float(np.linalg.norm(dq, axis=1).sum()),
        smoothness=float((dq**2).sum()),
        min_manipulability=float(manip.min()),
        mean_manipulability=float(manip.mean()),
        min_clearance_m=float(clear),
        joint_path=joints.tolist(),
        ee_path=problem.world.ee_position(joints).tolist(),
        joint_trajectory=traj.tolist(),
        joint_trajectory_t=constant_speed_times(traj).tolist(),
        joint_trajectory_timing=TIMING_CONSTANT_SPEED,
    )
