# OMPL BITstar (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:BITstar; parameters documented there
name: ompl_bit_star
params:
  rewire_factor: 1.1  # multiplier of the RRT*/BIT* rewiring radius or k
  samples_per_batch: 100  # samples per batch
  use_k_nearest: true  # rewire over k-nearest (true) or an r-disc (false)
  pruning: true  # prune the graph when the solution improves
  prune_threshold_fraction: 0.05  # prune after the best cost improves by this fraction
  just_in_time_sampling: false  # generate samples only when needed (needs a finite informed set)
  drop_samples_on_prune: false  # drop unconnected samples when pruning
  stop_on_soln_improvement: false  # return after every solution improvement
