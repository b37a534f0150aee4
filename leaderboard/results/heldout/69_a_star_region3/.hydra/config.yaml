planner:
  name: a_star
  params:
    resolution: 0.02
    connect_radius: null
    heuristic_weight: 1.0
region: 3
space: task
time_limit: 2.0
stop_at_first: false
max_iterations: null
runs: 3
seed: 0
queries: null
margin: 0.005
collision: fast
query_file: null
execute: false
record: false
resume: true
progress: false
problem_factory: tower
manipulability_threshold: 0.05
split: test
tower_variant: heavy_legs
