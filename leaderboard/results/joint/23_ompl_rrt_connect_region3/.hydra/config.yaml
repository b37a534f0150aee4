planner:
  name: ompl_rrt_connect
  params:
    range: null
    intermediate_states: false
region: 3
space: joint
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
tower_variant: null
