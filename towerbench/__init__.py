"""towerbench: motion-planning benchmark for a tower-climbing robot's 6-DOF arm in angle-steel towers.

Importing the package registers the Gymnasium environments (``TowerArm-v0`` …) lazily: the env
module itself is imported only when ``gymnasium.make`` is called.
"""

from __future__ import annotations

__version__ = "0.1.0"


def _register_envs() -> None:
    try:
        from towerbench.envs.registration import register_envs
    except ImportError:  # gymnasium missing or envs not built: the core still works
        return
    register_envs()


_register_envs()
