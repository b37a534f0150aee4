# OMPL FMT (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:FMT; parameters documented there
name: ompl_fmt
params:
  num_samples: 1000  # samples per batch (FMT* is single-batch unless extended_fmt)
  radius_multiplier: 1.1  # multiplier of the connection radius / k
  nearest_k: true  # connect to k nearest (true) or an r-disc (false)
  cache_cc: true  # cache collision checks between sample pairs
  heuristics: false  # order the open set by cost-to-come + cost-to-go
  extended_fmt: true  # add samples until a solution is found
