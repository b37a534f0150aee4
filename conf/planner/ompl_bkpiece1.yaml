# OMPL BKPIECE1 (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:BKPIECE1; parameters documented there
name: ompl_bkpiece1
params:
  range: null  # max extension per step (planning-space units: m or rad); null = 5 % of the bounds diagonal (the own planners' step_size); 0.0 = OMPL auto, 0.2 x max extent
  border_fraction: 0.9  # fraction of expansions from border cells of the projection grid
  failed_expansion_score_factor: 0.5  # cell score multiplier after a failed expansion
  min_valid_path_fraction: 0.5  # keep a motion if at least this fraction is valid
