# Slurm via submitit:  pip install -e ".[cluster]"   (hydra-submitit-launcher + submitit)
#   towerbench run -m hydra/launcher=submitit_slurm planner=bbirrt,rrt_star_connect region=1,2,3 runs=50 \
#       hydra.launcher.partition=cpu hydra.launcher.timeout_min=240
# Submitted from a login node: one array job, one task per Hydra job; the same job code path runs under
# hydra/launcher=submitit_local (tested in tests/test_cluster.py). This file extends the plugin's own
# "submitit_slurm" node and lists all its fields (hydra-submitit-launcher 1.2; a key it lacks is refused).
# One job = one planner × region × space: one core, because trials are single-threaded and PyBullet clients
# are per process. Other sbatch options: hydra.launcher.additional_parameters={mail-type:END}.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 240
cpus_per_task: 1
gpus_per_node: null
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 0
additional_parameters: {}
array_parallelism: 256
setup: null                # shell lines run before the job, e.g. ["module load python"]
