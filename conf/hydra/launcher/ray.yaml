# Ray:  pip install -e ".[cluster]"   (hydra-ray-launcher + ray)
#   towerbench run -m hydra/launcher=ray planner=bbirrt,rrt_star_connect region=1,2,3 runs=50          # local Ray
#   towerbench run -m hydra/launcher=ray hydra.launcher.ray.init.address=auto ...      # the cluster of this node
#   towerbench run -m hydra/launcher=ray hydra.launcher.ray.init.address=ray://HEAD:10001 ...   # Ray Client
# This file extends the plugin's own "ray" node (hydra-ray-launcher 1.2): `init` goes to ray.init(), `remote`
# to ray.remote() around each job. Each job builds its own PyBullet world inside its worker (nothing heavy
# is pickled) and writes its own dir under hydra.sweep.dir (a shared filesystem on a real cluster).
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null              # null: start a local Ray; "auto" (or RAY_ADDRESS) / "ray://host:10001": join a cluster
    # The plugin otherwise sets 75 MB here, which ray.init() refuses when it joins an existing cluster;
    # null lets Ray size the object store (jobs pass only configs and small summaries through it).
    object_store_memory: null
  remote:
    num_cpus: 1                # trials are single-threaded: one CPU per job
    max_calls: 1               # a fresh worker process per job: no state (OMPL's global RNG) carried between jobs
