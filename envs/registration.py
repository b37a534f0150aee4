"""Registration of the towerbench Gymnasium environments.

Called by ``import towerbench`` (Gymnasium 1.x dropped entry-point plugin discovery, so packages register on
import). Entry points are strings: the environment modules, and PyBullet with them, load only when
``gymnasium.make`` is called.
"""

from __future__ import annotations

from typing import Any

#: Registered ids → (entry point, default kwargs).
ENV_SPECS: dict[str, tuple[str, dict[str, Any]]] = {
    "TowerArm-v0": ("towerbench.envs.tower_arm:TowerArmEnv", {}),
    "TowerArmGoal-v0": ("towerbench.envs.goal_env:TowerArmGoalEnv", {}),
}
#: Default episode length (steps of ``dt``) enforced by Gymnasium's ``TimeLimit`` wrapper.
MAX_EPISODE_STEPS = 200


def register_envs() -> list[str]:
    """Register every towerbench environment with Gymnasium (idempotent).

    Returns:
        The ids registered by this call (empty when they were already registered).
    """
    import gymnasium

    added = []
    for env_id, (entry_point, kwargs) in ENV_SPECS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=entry_point,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=dict(kwargs),
        )
        added.append(env_id)
    return added


def towerbench_env_ids() -> list[str]:
    """Ids of all towerbench environments present in ``gymnasium.registry``."""
    import gymnasium

    return sorted(
        env_id
        for env_id, spec in gymnasium.registry.items()
        if isinstance(spec.entry_point, str) and spec.entry_point.startswith("towerbench.")
    )
