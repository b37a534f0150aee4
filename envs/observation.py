"""What the tower environments observe: the measured arm state, the observation spaces and vectors, ``info``."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces
from towerbench.envs.motion import N_LINKS

from towerbench import robot as rb
from towerbench.problem import arm_reach
from towerbench.robot.fk_compiled import manipulability_compiled
from towerbench.types import FloatArray
from towerbench.world import World


def measure(world: World, q: FloatArray, goal: FloatArray, clearance_cap: float) -> dict[str, Any]:
    """Everything observed at joints ``q`` (fresh arrays).

    Returns:
        ``q``, ``tip`` (tool-tip position, m), ``clearances`` (per arm link to the tower, m, within
        ``± clearance_cap``, exact: PyBullet's closest points), ``manipulability`` (normalized to [0, 1]) and
        ``distance`` (tool tip to ``goal``, m).
    """
    tip = np.asarray(world.ee_position(q), float).copy()
    clear = world.link_clearances(q, max_distance=clearance_cap)
    return {
        "q": np.array(q, float),
        "tip": tip,
        "clearances": np.clip(clear, -clearance_cap, clearance_cap),
        "manipulability": float(np.clip(manipulability_compiled(q) / rb.C_MAX, 0.0, 1.0)),
        "distance": float(np.linalg.norm(tip - goal)),
    }


@dataclasses.dataclass(frozen=True)
class ObservationBounds:
    """Bounds of the observed quantities for one world (the arm's reach around its shoulder).

    Attributes:
        lower: Joint lower limits (rad).
        upper: Joint upper limits (rad).
        pos_low: Lowest observable position (m): the shoulder minus the reach (plus 1 cm).
        pos_high: Highest observable position (m).
        rel_high: Bound of ``goal − tool tip`` per axis (m).
        clearance_cap: Cap of the link clearances (m).
    """

    lower: FloatArray
    upper: FloatArray
    pos_low: FloatArray
    pos_high: FloatArray
    rel_high: FloatArray
    clearance_cap: float

    @classmethod
    def for_world(cls, world: World, clearance_cap: float) -> ObservationBounds:
        """The bounds for the arm standing in ``world``."""
        base = world.base_pose
        shoulder = base[:3, :3] @ np.array([0.0, 0.0, rb.MDH_D[0]]) + base[:3, 3]
        reach = arm_reach() + 0.01
        return cls(
            lower=np.asarray(rb.JOINT_LOWER, float),
            upper=np.asarray(rb.JOINT_UPPER, float),
            pos_low=shoulder - reach,
            pos_high=shoulder + reach,
            rel_high=np.full(3, 2 * reach),
            clearance_cap=float(clearance_cap),
        )

    def _goal_free(self) -> tuple[np.ndarray, np.ndarray]:
        cap = self.clearance_cap
        low = np.concatenate([self.lower, self.pos_low, np.full(N_LINKS, -cap), [0.0]])
        high = np.concatenate([self.upper, self.pos_high, np.full(N_LINKS, cap), [1.0]])
        return low, high

    def box_space(self) -> spaces.Box:
        """``TowerArm-v0``'s ``Box((23,))``: joints, tool tip, goal, goal − tip, clearances, manipulability."""
        cap = self.clearance_cap
        low = np.concatenate([self.lower, self.pos_low, self.pos_low, -self.rel_high, np.full(N_LINKS, -cap), [0.0]])
        high = np.concatenate([self.upper, self.pos_high, self.pos_high, self.rel_high, np.full(N_LINKS, cap), [1.0]])
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    def box_observation(self, state: dict[str, Any], goal: FloatArray) -> np.ndarray:
        """The ``Box`` observation of a measured state, clipped into :meth:`box_space`."""
        tip = np.clip(state["tip"], self.pos_low, self.pos_high)
        clipped_goal = np.clip(goal, self.pos_low, self.pos_high)
        rel = np.clip(goal - state["tip"], -self.rel_high, self.rel_high)
        obs = np.concatenate([state["q"], tip, clipped_goal, rel, state["clearances"], [state["manipulability"]]])
        return obs.astype(np.float32)

    def goal_space(self) -> spaces.Dict:
        """``TowerArmGoal-v0``'s ``Dict``: goal-free ``observation`` (17), ``achieved_goal``, ``desired_goal``."""
        low, high = self._goal_free()
        goal = spaces.Box(self.pos_low.astype(np.float32), self.pos_high.astype(np.float32), dtype=np.float32)
        return spaces.Dict(
            {
                "observation": spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )

    def goal_observation(self, state: dict[str, Any], goal: FloatArray) -> dict[str, np.ndarray]:
        """The ``Dict`` observation of a measured state, clipped into :meth:`goal_space`."""
        tip = np.clip(state["tip"], self.pos_low, self.pos_high)
        obs = np.concatenate([state["q"], tip, state["clearances"], [state["manipulability"]]])
        return {
            "observation": obs.astype(np.float32),
            "achieved_goal": tip.astype(np.float32),
            "desired_goal": np.clip(goal, self.pos_low, self.pos_high).astype(np.float32),
        }


def step_info(
    state: dict[str, Any],
    goal_tolerance: float,
    collision: bool,
    n_checks: int,
    query_index: int,
    query_id: int,
) -> dict[str, Any]:
    """A fresh ``info`` dict (see the ``Info`` section of :class:`towerbench.envs.TowerArmEnv`)."""
    return {
        "is_success": bool(state["distance"] <= goal_tolerance),
        "collision": bool(collision),
        "distance": float(state["distance"]),
        "clearance": float(state["clearances"].min()),
        "link_clearances": state["clearances"].copy(),
        "manipulability": float(state["manipulability"]),
        "query": int(query_index),
        "query_id": int(query_id),
        "n_checks": int(n_checks),
    }
