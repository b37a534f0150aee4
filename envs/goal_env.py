"""``TowerArmGoal-v0``: the goal-conditioned form of ``TowerArm-v0`` (Dict observation, for HER)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from towerbench.envs.tower_arm import TowerArmEnv


def _flags(info: Any, key: str, shape: tuple[int, ...]) -> np.ndarray | float:
    """``info[key]`` as float(s) for one info dict or an array/list of them (HER passes arrays of dicts)."""
    if isinstance(info, Mapping):
        return float(bool(info.get(key, False)))
    items = np.asarray(info, dtype=object).ravel()
    return np.array([float(bool(i.get(key, False))) if isinstance(i, Mapping) else 0.0 for i in items]).reshape(shape)


class TowerArmGoalEnv(TowerArmEnv):
    """Goal-conditioned ``TowerArm``: the same world, actions, dynamics and starts, with a Dict observation.

    ## Description
    As :class:`towerbench.envs.tower_arm.TowerArmEnv`, in the goal-conditioned form that hindsight experience
    replay (SB3's ``HerReplayBuffer``) relabels: the reward is a function of the achieved and desired goals
    (and the goal-independent ``info["collision"]``), computed by the vectorized :meth:`compute_reward`.

    ## Action Space
    ``Box(-1, 1, (6,), float32)``, as ``TowerArm-v0``.

    ## Observation Space
    ``Dict`` of float32 boxes:

    * ``observation`` ``(17,)``: 0–5 joint angles (rad), 6–8 tool-tip position (m), 9–15 per-link clearance
      to the tower (m, capped at ``± clearance_cap``), 16 manipulability / C_MAX — nothing that depends on the
      goal, so relabeled goals stay consistent;
    * ``achieved_goal`` ``(3,)``: the tool-tip position (m);
    * ``desired_goal`` ``(3,)``: the goal tool-tip position (m).

    ## Rewards
    ``d = ‖achieved_goal − desired_goal‖``; ``reward_type="sparse"`` (default): ``−[d > goal_tolerance] −
    collision``; ``"dense"``: ``−d − 5·collision`` (``RewardWeights.collision``).

    ## Starting State
    As ``TowerArm-v0``.

    ## Episode End
    By default neither success nor a collision terminates (a collision stops the arm at the last free
    configuration and is penalized), so an episode's length does not depend on the goal — what HER's
    relabeling assumes. Truncation after ``max_episode_steps`` (200) by ``TimeLimit``.

    ## Arguments
    Those of ``TowerArm-v0``; here ``reward_type`` defaults to ``"sparse"`` and ``terminate_on_success`` and
    ``terminate_on_collision`` to ``False``.

    ## Info
    As ``TowerArm-v0`` (``info["collision"]`` is what :meth:`compute_reward` reads besides the goals).

    ## Version History
    * v0: initial version.
    """

    def __init__(
        self,
        region: int | str = 2,
        control_mode: str = "joint_velocity",
        reward_type: str = "sparse",
        margin: float = 0.005,
        render_mode: str | None = None,
        queries: Any = None,
        terminate_on_success: bool = False,
        terminate_on_collision: bool = False,
        reward_weights: Mapping[str, float] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            region=region,
            control_mode=control_mode,
            reward_type=reward_type,
            margin=margin,
            render_mode=render_mode,
            queries=queries,
            terminate_on_success=terminate_on_success,
            terminate_on_collision=terminate_on_collision,
            reward_weights=reward_weights,
            **kwargs,
        )

    def _make_observation_space(self) -> spaces.Space[Any]:
        return self._bounds.goal_space()

    def _observation(self) -> dict[str, np.ndarray]:
        return self._bounds.goal_observation(self._state, self._goal)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, _, terminated, truncated, info = super().step(action)
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        return obs, reward, terminated, truncated, info

    def compute_reward(
        self,
        achieved_goal: np.ndarray,
        desired_goal: np.ndarray,
        info: Mapping[str, Any] | Sequence[Any] | None,
    ) -> np.ndarray | float:
        """Reward of achieving ``achieved_goal`` when ``desired_goal`` was asked (vectorized over rows).

        Args:
            achieved_goal: Tool-tip positions, shape ``(3,)`` or ``(..., 3)``.
            desired_goal: Goal positions of the same shape.
            info: One step's info dict, or an array/list of them (one per row); only ``"collision"`` is read.

        Returns:
            A float for one goal pair, else an array of shape ``achieved_goal.shape[:-1]``.
        """
        d = np.linalg.norm(np.asarray(achieved_goal, np.float64) - np.asarray(desired_goal, np.float64), axis=-1)
        collision = _flags(info, "collision", d.shape) if info is not None else 0.0
        if self.reward_type == "sparse":
            r = -(d > self.goal_tolerance).astype(np.float64) - collision
        else:
            r = -d - self.weights.collision * collision
        return float(r) if np.ndim(r) == 0 else np.asarray(r, np.float64)
