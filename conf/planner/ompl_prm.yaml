# OMPL PRM (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:PRM; parameters documented there
# Ignores budget.max_iterations (OMPL checks termination from a second thread); not bit-reproducible
name: ompl_prm
params:
  max_nearest_neighbors: 10  # roadmap neighbours tried per new milestone (k)
