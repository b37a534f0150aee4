"""towerbench: motion-planning benchmark for a tower-climbing robot's 6-DOF arm in angle-steel towers.

Importing the package registers the Gymnasium environments (``TowerArm-v0`` …) lazily: the env
module itself is imported only when ``gymnasium.make`` is called.
"""

from __future__ import annotations

__version__ = "0.1.0"


def _register_envs() -> None:
    # lazy string entry points (Gymnasium's way): registering imports neither the envs nor PyBullet
    from towerbench.envs.registration import register_envs

    register_envs()


_register_envs()
