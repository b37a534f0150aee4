planner:
  name: ompl_bit_star
  params:
    rewire_factor: 1.1
    samples_per_batch: 100
    use_k_nearest: true
    pruning: true
    prune_threshold_fraction: 0.05
    just_in_time_sampling: false
    drop_samples_on_prune: false
    stop_on_soln_improvement: false
region:
  id: 3
  name: region3
  description: ''
space: task
time_limit: 2.0
stop_at_first: false
max_iterations: null
runs: 5
seed: 0
queries:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
margin: 0.005
collision: fast
query_file: null
execute: false
record: false
resume: true
progress: false
problem_factory: towerbench.bench.runner:tower_problems
