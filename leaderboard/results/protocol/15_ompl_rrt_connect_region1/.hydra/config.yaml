planner:
  name: ompl_rrt_connect
  params:
    range: 0.0
    intermediate_states: false
region:
  id: 1
  name: region1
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
