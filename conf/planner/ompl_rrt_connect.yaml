# OMPL RRTConnect (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:RRTConnect; parameters documented there
name: ompl_rrt_connect
params:
  range: null  # max extension per step (planning-space units: m or rad); null = 5 % of the bounds diagonal (the own planners' step_size); 0.0 = OMPL auto, 0.2 x max extent
  intermediate_states: false  # keep the intermediate states of each extension as tree vertices
