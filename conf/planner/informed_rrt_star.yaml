# Informed RRT* (Gammell et al. 2014; seed baseline), single tree
name: informed_rrt_star
params:
  iter_max: 1000  # iteration cap (single tree: more than the bidirectional planners); null = only the Budget stops
  step_size: null  # steering step (m or rad); null = 5 % of the bounds' diagonal
  goal_bias: 0.05  # probability of sampling the goal before the first solution
  rewire_radius: null  # cap of the choose-parent/rewire radius; null = 2·step_size
  gamma: null  # RRT* radius constant; null = 2(1+1/d)^(1/d)(μ/ζ_d)^(1/d)
  prune_threshold: 0.05  # prune after the best cost drops by this fraction
  informed: true  # switch: sample the informed ellipsoid (c_best, c_min) after the first solution (§3.4)
