# OMPL RRT (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:RRT; parameters documented there
name: ompl_rrt
params:
  range: null  # max extension per step (planning-space units: m or rad); null = 5 % of the bounds diagonal (the own planners' step_size); 0.0 = OMPL auto, 0.2 x max extent
  goal_bias: 0.05  # probability of sampling the goal
  intermediate_states: false  # keep the intermediate states of each extension as tree vertices
