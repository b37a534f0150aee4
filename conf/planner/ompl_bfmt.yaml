# OMPL BFMT (ompl 2.0.1 wheel); values are OMPL's own defaults
# Planner class: towerbench.planners.ompl_planners:BFMT; parameters documented there
name: ompl_bfmt
params:
  num_samples: 1000  # samples per batch (FMT* is single-batch unless extended_fmt)
  radius_multiplier: 1.0  # multiplier of the connection radius / k
  nearest_k: true  # connect to k nearest (true) or an r-disc (false)
  cache_cc: true  # cache collision checks between sample pairs
  heuristics: true  # order the open set by cost-to-come + cost-to-go
  extended_fmt: true  # add samples until a solution is found
