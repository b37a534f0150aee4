# OMPL RRTConnect (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:RRTConnect; parameters documented there
name: ompl_rrt_connect
params:
  range: 0.0  # max extension per step (planning-space units: m or rad); 0.0 = OMPL auto, 0.2 x max extent of the bounds
  intermediate_states: false  # keep the intermediate states of each extension as tree vertices
