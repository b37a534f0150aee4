# towerbench run: the benchmark (Hydra app). Schema: towerbench.experiment.config.RunConfig.
#   towerbench run planner=bbirrt region=2 [space=joint] [runs=50] [queries=[0,3]] [time_limit=5]
#   towerbench run -m planner=bbirrt,rrt_star_connect region=1,2 hydra/launcher=joblib   (Hydra flags first)
# Own planner configs: towerbench run --config-dir DIR planner=my   (DIR/planner/my.yaml: name + params)
defaults:
  - run_schema
  - planner: bbirrt
  - override hydra/help: towerbench
  - _self_

region: 2              # tower region 1 | 2 | 3 (a plain key, not a group: region=2 and -m region=1,2,3 work)

space: task            # task (3-D tool-tip position, fixed orientation) | joint (6-D)
                       # | task_free (4-D: tool-tip position + tool rotation about its axis, as psi*L in m)
time_limit: 5.0        # s per trial
stop_at_first: false   # stop at the first exact solution
max_iterations: null   # iteration cap per trial (null: none)
runs: 1                # repeats per query (the paper's tables: 50), each with its own derived seed
seed: 0                # trial seeds derive from (seed, region, query, run)
queries: null          # indices into the region's query set, e.g. [0,3]; null: all
margin: 0.005          # collision margin (m)
collision: fast        # fast (conservative numba spheres) | exact (PyBullet); paths are always re-checked exactly
query_file: null       # optional path to a user query file (towerbench-queries/1 format); named = the paper's Tests A/B
execute: false         # execute every successful path in simulation (TOPP-RA + PyBullet) and record the outcome
record: true           # MCAP recording of the trials (trials.mcap, for Foxglove)
resume: true           # skip trials already in this output dir's results.jsonl
progress: true         # progress bar on stderr
split: null            # tuning | test: the screened query set of that split (null: the legacy frozen set)
tower_variant: null    # a held-out tower variant (towerbench.tower.variants), with split=test
manipulability_threshold: 0.05  # success = executable: every dense configuration >= this fraction of C_MAX

hydra:
  run:
    dir: outputs/${planner.name}/region${region}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${planner.name}_region${region}
  job:
    name: towerbench_run   # Hydra's log file: <output dir>/towerbench_run.log
    chdir: false
