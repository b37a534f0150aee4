"""Reward terms of the tower environments: the weights, their validation and the per-step reward."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from towerbench.errors import ConfigError
from towerbench.types import FloatArray

REWARD_TYPES = ("dense", "sparse")


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the ``Rewards`` section of :class:`towerbench.envs.TowerArmEnv`).

    Every weight is a finite number ≥ 0 (the formula fixes each term's sign) and ``singularity_threshold``
    is > 0; anything else raises :class:`towerbench.errors.ConfigError` at construction, so a NaN weight
    cannot silently turn every reward into NaN.

    Attributes:
        progress: Reward per metre the tool tip gets closer to the goal (dense).
        success: Bonus when the goal is reached (dense; the sparse reward is 1).
        collision: Penalty when the commanded motion hits the tower or the robot itself (sparse: 1).
        singularity: Largest per-step penalty near a singularity (dense).
        singularity_threshold: Normalized manipulability below which the singularity penalty grows linearly.
        action: Weight of the mean squared action (dense).
    """

    progress: float = 10.0
    success: float = 5.0
    collision: float = 5.0
    singularity: float = 0.1
    singularity_threshold: float = 0.1
    action: float = 0.01

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ConfigError(f"reward weight {field.name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"reward weight {field.name} must be finite and >= 0, got {value!r}")
            # frozen: normalize numpy scalars to float through object.__setattr__
            object.__setattr__(self, field.name, float(value))
        if self.singularity_threshold <= 0:
            raise ConfigError(f"reward weight singularity_threshold must be > 0, got {self.singularity_threshold}")

    @classmethod
    def from_mapping(cls, weights: Mapping[str, Any] | RewardWeights | None) -> RewardWeights:
        """Defaults overridden by ``weights`` (a mapping of field names, or an instance kept as is).

        Raises:
            ConfigError: Not a mapping, an unknown name (the message lists the known ones) or a bad value.
        """
        if weights is None:
            return cls()
        if isinstance(weights, RewardWeights):
            return weights
        if not isinstance(weights, Mapping):
            raise ConfigError(f"reward_weights must be a mapping of weight names, got {weights!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(str(k) for k in weights if k not in names)
        if unknown:
            raise ConfigError(f"unknown reward weight(s) {unknown}; known: {', '.join(names)}")
        return cls(**{str(k): v for k, v in weights.items()})


def step_reward(
    reward_type: str, weights: RewardWeights, d0: float, action: FloatArray, info: Mapping[str, Any]
) -> float:
    """The reward of one step.

    Args:
        reward_type: ``"dense"`` or ``"sparse"``.
        weights: The term weights.
        d0: Tool-tip–goal distance before the step (m); ``info["distance"]`` is the one after it.
        action: The clipped action.
        info: The step's info (``is_success``, ``collision``, ``distance``, ``manipulability``).

    Returns:
        Sparse: ``success − collision``; dense: progress, success bonus, collision penalty, singularity
        penalty and action cost, weighted by ``weights``.
    """
    success, collision = float(info["is_success"]), float(info["collision"])
    if reward_type == "sparse":
        return success - collision
    sing = max(0.0, 1.0 - info["manipulability"] / weights.singularity_threshold)
    return float(
        weights.progress * (d0 - info["distance"])
        + weights.success * success
        - weights.collision * collision
        - weights.singularity * sing
        - weights.action * float(action @ action) / len(action)
    )
