# towerbench train: reinforcement learning on the tower env (needs the `rl` extra: stable-baselines3, torch).
#   towerbench train algo=sac region=2 total_timesteps=100000
#   towerbench train algo=td3 env=TowerArmGoal-v0 her=true out=runs/td3_her
#   towerbench train algo=ppo n_envs=4 control_mode=joint_delta n_steps=1024 +algo_kwargs.ent_coef=0.01 +algo_kwargs.verbose=1
# Writes into `out`: progress.csv (SB3 logger; TensorBoard events too when tensorboard is installed), monitor/
# (Monitor CSVs), evaluations.npz + best_model.zip (EvalCallback on eval_queries), checkpoints/, model.zip,
# eval.json (final held-out evaluation) and config.yaml.

algo: sac                 # sac | td3 | ppo (stable-baselines3), CPU, one torch thread
env: TowerArm-v0          # TowerArm-v0 | TowerArmGoal-v0 (Dict observation; HER with sac/td3)
region: 2                 # tower region: 1 | 2 | 3 (or its name)
control_mode: joint_velocity   # joint_velocity | joint_delta
reward_type: null         # dense | sparse; null: the env's default (TowerArm dense, TowerArmGoal sparse)
max_episode_steps: 200    # TimeLimit (steps of dt = 0.05 s)
margin: 0.005             # collision margin to the tower (m)
collision: fast           # fast (numba checker, PyBullet confirms its flags) | exact (PyBullet only): same verdicts
n_envs: 1                 # parallel training envs
vec_env: auto             # auto (subproc when n_envs > 1) | subproc | dummy
total_timesteps: 100000
seed: 0                   # seeds torch, numpy and the envs (results still differ across torch versions)
train_queries: train      # all | train | test | a query file: the pool episodes are drawn from while training
eval_queries: test        # the held-out split (or a query file) evaluated after training, one episode per query
eval_repeats: 1           # deterministic policy: repeats only differ where the env does
eval_freq: 10000          # EvalCallback every this many env steps (all envs together) on eval_queries; 0: off
checkpoint_freq: 50000    # CheckpointCallback every this many env steps; 0: off
her: true                 # HerReplayBuffer for TowerArmGoal-v0 with sac/td3
n_sampled_goal: 4         # HER: relabeled goals per transition ("future" strategy)
progress: true            # tqdm progress bar on stderr
# common algorithm settings (null: stable-baselines3's default)
learning_rate: null
batch_size: null
gamma: null
learning_starts: null     # sac/td3 (with HER at least two episodes by default)
buffer_size: null         # sac/td3
n_steps: null             # ppo rollout length
net_arch: null            # e.g. [256,256]
# any other constructor argument of the algorithm, overriding the defaults above and towerbench's
# (verbose=0, device=cpu, seed=seed): +algo_kwargs.NAME=VALUE, e.g. +algo_kwargs.verbose=1 (also logs to stdout)
algo_kwargs: {}
out: outputs/train/${algo}/region${region}/${now:%Y-%m-%d_%H-%M-%S}
