# Ray (documented, not tested here). Needs:  pip install hydra-ray-launcher   (and a Ray cluster or local ray)
#   towerbench run -m hydra/launcher=ray planner=bbirrt,rrt_star_connect region=1,2,3 runs=50
# This file shadows the plugin's own "ray" node, so it lists the plugin's fields (hydra-ray-launcher 1.2).
# Each job builds its own PyBullet world inside the worker (nothing heavy is pickled); one CPU per job.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null        # null: start a local Ray; "auto" or "ray://host:10001" to join a cluster
  remote:
    num_cpus: 1
    max_calls: 1         # a fresh worker process per job: no state (or OMPL RNG) carried between jobs
