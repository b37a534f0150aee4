# OMPL AORRTC (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:AORRTC; parameters documented there
# Ignores the cost threshold: budget.stop_at_first is enforced by towerbench's termination condition
name: ompl_aorrtc
params:
  range: null  # max extension per step (planning-space units: m or rad); null = 5 % of the bounds diagonal (the own planners' step_size); 0.0 = OMPL auto, 0.2 x max extent
