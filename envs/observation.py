"""What the tower environments observe: the measured arm state, the observation spaces and vectors, ``info``."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np
from gymnasium import spaces
from towerbench.envs.motion import N_LINKS

from towerbench import robot as rb
from towerbench.collision.distance import LinkClearances
from towerbench.errors import ConfigError
from towerbench.problem import arm_reach
from towerbench.types import FloatArray
from towerbench.world import World

#: How the observation's link clearances are computed: ``"fast"`` (the compiled capsule distance of
#: :class:`towerbench.collision.distance.LinkClearances`, a lower bound of PyBullet's within ~1 mm) or
#: ``"exact"`` (PyBullet's closest points, :meth:`towerbench.world.World.link_clearances`; ~10x slower).
CLEARANCE_MODES = ("fast", "exact")


class Measurer:
    """Everything the environments observe at a configuration, for one world.

    Args:
        world: The environment's world.
        clearance_cap: Cap of the link clearances (m).
        mode: One of :data:`CLEARANCE_MODES`.

    Raises:
        ConfigError: An unknown ``mode``.
    """

    def __init__(self, world: World, clearance_cap: float, mode: str = "fast") -> None:
        if mode not in CLEARANCE_MODES:
            raise ConfigError(f"unknown clearance mode {mode!r}; choose one of {', '.join(CLEARANCE_MODES)}")
        self.world = world
        self.clearance_cap = float(clearance_cap)
        self.mode = mode
        #: The compiled distances (also the motion screen's tower data, whatever ``mode``).
        self.fast = LinkClearances(world)

    def warm(self) -> None:
        """Compile (or load from numba's cache) the measuring kernels, at the home configuration."""
        self.fast.observe(rb.HOME_Q, self.clearance_cap)

    def clearances(self, q: FloatArray) -> FloatArray:
        """Per-link signed clearances (m) to the tower at ``q``, within ``± clearance_cap``."""
        cap = self.clearance_cap
        clear = self.fast(q, cap) if self.mode == "fast" else self.world.link_clearances(q, max_distance=cap)
        return np.clip(clear, -cap, cap)

    def __call__(self, q: FloatArray, goal: FloatArray) -> dict[str, Any]:
        """Everything observed at joints ``q`` (fresh arrays).

        Returns:
            ``q``, ``tip`` (tool-tip position, m, compiled FK), ``clearances`` (per arm link to the tower,
            m, within ``± clearance_cap``: see :data:`CLEARANCE_MODES`), ``manipulability`` (normalized to
            [0, 1]) and ``distance`` (tool tip to ``goal``, m).
        """
        q = np.array(q, float)
        cap = self.clearance_cap
        tip, clear, manip = self.fast.observe(q, cap)
        if self.mode == "exact":
            clear = self.world.link_clearances(q, max_distance=cap)
        d = tip - goal
        return {
            "q": q,
            "tip": tip,
            "clearances": np.clip(clear, -cap, cap),
            "manipulability": min(max(manip / rb.C_MAX, 0.0), 1.0),
            "distance": math.sqrt(float(d @ d)),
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

    @functools.cached_property
    def _box_bounds(self) -> tuple[FloatArray, FloatArray]:
        cap = self.clearance_cap
        low = np.concatenate([self.lower, self.pos_low, self.pos_low, -self.rel_high, np.full(N_LINKS, -cap), [0.0]])
        high = np.concatenate([self.upper, self.pos_high, self.pos_high, self.rel_high, np.full(N_LINKS, cap), [1.0]])
        return low, high

    def box_observation(self, state: dict[str, Any], goal: FloatArray) -> np.ndarray:
        """The ``Box`` observation of a measured state, clipped into :meth:`box_space` (in float64, then cast)."""
        tip = state["tip"]
        obs = np.concatenate([state["q"], tip, goal, goal - tip, state["clearances"], [state["manipulability"]]])
        low, high = self._box_bounds
        return np.clip(obs, low, high, out=obs).astype(np.float32)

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
