"""The towerbench Gymnasium environments (installed as ``towerbench.envs``): environments only.

* ``TowerArm-v0`` (:class:`towerbench.envs.tower_arm.TowerArmEnv`) and ``TowerArmGoal-v0``
  (:class:`towerbench.envs.goal_env.TowerArmGoalEnv`), registered by ``import towerbench`` with lazy string
  entry points (:mod:`towerbench.envs.registration`): PyBullet loads only when an environment is made;
* their parts: :mod:`~towerbench.envs.rewards`, :mod:`~towerbench.envs.observation`,
  :mod:`~towerbench.envs.motion` (the step motion check: fast screen, exact confirmation) and
  :mod:`~towerbench.envs.rendering`.

Training on them lives in :mod:`towerbench.training`.
"""
