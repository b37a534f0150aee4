"""The planning-problem protocol: the only thing a planner plugin ever sees.

It has the shape of OMPL's ``SpaceInformation`` and of caelan/motion-planners' function set
(sample, distance, extend, collision), with the RNG always passed in. No PyBullet is visible.
A concrete implementation over the tower world is :class:`towerbench.problem.PlanningProblem`;
:class:`towerbench.testing.ToyProblem` is a pure-numpy one for unit tests.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from towerbench.types import BoolArray, FloatArray, State

#: The planning spaces, the one definition: ``problem``, the run config and ``gen-queries`` import it.
SPACES = ("task", "joint", "task_free")


@runtime_checkable
class ProblemAPI(Protocol):
    """What planners receive.

    Attributes:
        space: ``"task"`` (3-D end-effector position, fixed tool orientation, IK on a fixed branch),
            ``"joint"`` (6-D configuration space) or ``"task_free"`` (5-D: the tool-tip position and the tool
            axis tilted within a cone, IK on the query's branch).
        dim: Dimension of the planning space.
        lower: Lower bounds of the planning space, shape ``(dim,)``.
        upper: Upper bounds, shape ``(dim,)``.
        start: Start state, shape ``(dim,)``.
        goal: Goal state, shape ``(dim,)``.
        resolution: Longest step (planning-space units) that ``is_motion_valid`` takes between
            checked states; finer than the thinnest tower member.
        n_collision_checks: Counter of single-state validity checks performed so far.
        n_motion_checks: Counter of motion (edge) checks performed so far.
    """

    space: str
    dim: int
    lower: FloatArray
    upper: FloatArray
    start: State
    goal: State
    resolution: float
    n_collision_checks: int
    n_motion_checks: int

    def is_valid(self, x: State) -> bool:
        """Whether state ``x`` is collision-free (within the margin), in limits and (task) reachable."""
        ...

    def is_valid_batch(self, xs: FloatArray) -> BoolArray:
        """Vectorized :meth:`is_valid` over rows of ``xs``."""
        ...

    def is_motion_valid(self, a: State, b: State) -> bool:
        """Whether the straight motion a→b (in the planning space) is valid at ``resolution``."""
        ...

    def is_motion_valid_batch(self, a: FloatArray, b: FloatArray) -> BoolArray:
        """Vectorized :meth:`is_motion_valid` over row pairs."""
        ...

    def distance(self, a: State, b: State) -> float:
        """Metric of the planning space (Euclidean)."""
        ...

    def sample(self, rng: np.random.Generator) -> State:
        """A uniform sample of the bounds (not necessarily valid)."""
        ...

    def to_joints(self, x: State) -> FloatArray | None:
        """Joint vector for state ``x`` (IK on the query's branch in task space), or None."""
        ...

    def ee_position(self, x: State) -> FloatArray:
        """End-effector position (metres, world frame) of state ``x``."""
        ...

    def manipulability(self, q: FloatArray) -> float:
        """Yoshikawa manipulability sqrt(det(J Jᵀ)) of joint vector ``q``."""
        ...

    @property
    def manipulability_max(self) -> float:
        """C_max: the maximum manipulability over feasible configurations (cached per robot)."""
        ...

    def clearance(self, x: State) -> float:
        """Signed distance (m) from the robot to the tower at state ``x`` (negative = penetration)."""
        ...

    def dense_check(self, path: FloatArray) -> tuple[bool, int]:
        """Re-check a whole path at a fine resolution with the exact checker.

        Returns:
            ``(ok, index)`` where ``index`` is the first failing segment or -1.
        """
        ...
