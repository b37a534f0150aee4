# Learned-sampler RRT* Connect: rrt_star_connect whose uniform samples are, with probability lam, drawn from
# a Gaussian-mixture waypoint density fitted to successful bbirrt paths (towerbench train-sampler).
# Planner class: towerbench.planners.learned; model: towerbench.planners.learned_model. Task space only.
name: learned
params:
  lam: 0.5  # λ: probability that a non-goal-biased sample comes from the learned model (1 − λ: uniform); 0 = rrt_star_connect
  model: null  # path of a trained .npz model; null = the shipped assets/models/learned_sampler.npz
  region: null  # which region's mixture to use; null = recognised from the problem's bounds (pooled mixture if unknown)
  max_redraws: 10  # model samples outside the bounds are redrawn this often, then a uniform sample is used
  # --- everything below is rrt_star_connect's, unchanged, so the comparison isolates the sampler ---
  iter_max: null  # cap on all iterations (as rrt_star_connect); null = none
  refine_iterations: 10  # iterations after the first connection (as rrt_star_connect); null = only iter_max/Budget
  step_size: null  # steering step (m); null = 5 % of the bounds' diagonal
  L_step: null  # unused (bas is off)
  eta: 0.05  # unused (bas is off)
  d0: null  # unused (bas is off)
  alpha: 0.5  # unused (multi_constraint is off)
  goal_bias: 0.05  # probability of sampling the other tree's root (applied before the learned/uniform mix)
  bas_phase_iterations: 100  # unused (bas is off)
  bas_max_redraws: 10  # unused (bas is off)
  rewire_radius: null  # cap of the RRT* choose-parent/rewire radius; null = 2·step_size
  gamma: null  # RRT* radius constant; null = 2(1+1/d)^(1/d)(μ/ζ_d)^(1/d)
  objective_k: 10  # unused (multi_constraint is off)
  objective_fallback: true  # when the objective's node is blocked toward the sample, extend from the nearest node instead (not in the paper; see docs/planners.md)
  prune_threshold: 0.05  # unused (informed is off)
  max_probes: 4000  # unused (bas is off)
  bas: false  # switch off, as in rrt_star_connect
  multi_constraint: false  # switch off, as in rrt_star_connect
  informed: false  # switch off, as in rrt_star_connect
  objective_cost: false  # switch: choose-parent and rewiring minimise the multi-constraint cost (off, as in rrt_star_connect)
