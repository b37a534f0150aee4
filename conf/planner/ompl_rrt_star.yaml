# OMPL RRTstar (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:RRTstar; parameters documented there
name: ompl_rrt_star
params:
  range: null  # max extension per step (planning-space units: m or rad); null = 5 % of the bounds diagonal (the own planners' step_size); 0.0 = OMPL auto, 0.2 x max extent
  goal_bias: 0.05  # probability of sampling the goal
  rewire_factor: 1.1  # multiplier of the RRT*/BIT* rewiring radius or k
  use_k_nearest: true  # rewire over k-nearest (true) or an r-disc (false)
  delay_cc: true  # delay collision checks until a candidate parent is cheaper
  prune_threshold: 0.05  # prune the tree after the best cost improves by this fraction
  tree_pruning: false  # prune vertices that cannot improve the solution
  informed_sampling: false  # sample the informed ellipsoid after the first solution
  sample_rejection: false  # reject samples that cannot improve the solution
  new_state_rejection: false  # reject new states that cannot improve the solution
  admissible_cost_to_come: true  # use an admissible cost-to-come estimate when pruning
  focus_search: false  # focus the search on the informed set (pruning + rejection)
