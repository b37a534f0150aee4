# OMPL PRMstar (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:PRMstar; parameters documented there
# Ignores budget.max_iterations (OMPL checks termination from a second thread); not bit-reproducible
name: ompl_prm_star
params: {}  # PRM* uses OMPL's k* connection strategy: nothing to tune
