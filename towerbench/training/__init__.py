"""Learning on the benchmark: reinforcement learning on the Gym environments and the learned sampler's fit.

The room above the environments (:mod:`towerbench.envs`), the planners and the benchmark (:mod:`towerbench.bench`),
which import nothing from here:

* :mod:`towerbench.training.sb3`: ``towerbench train``, stable-baselines3 agents on ``TowerArm-v0`` /
  ``TowerArmGoal-v0`` (the ``rl`` extra), evaluated on the held-out queries;
* :mod:`towerbench.training.baselines`: PPO, SAC and SAC+HER over seeds, learning curves and the table under
  ``leaderboard/rl/`` (``towerbench rl-baselines``);
* :mod:`towerbench.training.env_speed`: random-action steps/s of the envs, side by side with PandaReach-v3;
* :mod:`towerbench.training.sampler`: ``towerbench train-sampler`` / ``eval-sampler``, the ``learned``
  planner's sampling model fitted to reference paths on the training queries.

The training modules draw from the query sets' train/test episode pools, :func:`towerbench.queries.model.episode_pool`.
"""
