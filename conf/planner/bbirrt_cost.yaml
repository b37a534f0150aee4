# BBI-RRT* Connect with the multi-constraint objective as the tree's cost (choose-parent and rewiring; issue 12)
# Planner class: towerbench.planners.bbirrt; parameters (types, ranges) documented in towerbench/planners/common/rrt_star_connect_core.py
name: bbirrt_cost
params:
  iter_max: null  # iter_max (Alg. 1): cap on all iterations (the paper gives no value); null = none (refine_iterations and the run's Budget stop the search)
  refine_iterations: 10  # iterations after the first connection (the informed phase's length; not in the paper); null = only iter_max/Budget
  step_size: null  # steering step of tree expansion (planning-space units: m or rad); null = 5 % of the bounds' diagonal
  L_step: null  # L_step (§3.2): initial BAS step length; null = step_size
  eta: 0.05  # η (§3.2): attenuation coefficient, step = L_step·e^(−η t), t = non-improving BAS updates
  d0: null  # d0 (§3.2): initial antenna spacing, decays like the step; null = L_step (the seed's reading)
  alpha: 0.5  # α (§3.3): weight of smoothness R̄ vs. operability M̄ in O = P̄ + αR̄ + (1−α)M̄
  goal_bias: 0.05  # probability of sampling the other tree's root in the uniform phase
  bas_phase_iterations: 100  # iterations of the early (BAS-guided) phase unless the trees connect first
  bas_max_redraws: 10  # direction redraws (Eq. 3) after a colliding beetle move before it counts as a stall
  rewire_radius: null  # cap of the RRT* choose-parent/rewire radius; null = 2·step_size
  gamma: null  # RRT* radius constant, r = min(rewire_radius, γ(log n/n)^(1/d)); null = 2(1+1/d)^(1/d)(μ/ζ_d)^(1/d)
  objective_k: 10  # node selection evaluates O(x) over the k nearest nodes (0 = all nodes, §3.3 read literally)
  objective_fallback: true  # when the objective's node is blocked toward the sample, extend from the nearest node instead (not in the paper; see docs/planners.md)
  prune_threshold: 0.05  # prune the trees (informed phase) after the best cost drops by this fraction
  max_probes: 4000  # cap on recorded BAS antenna/beetle points in result.extra['bas_probes']
  bas: true  # switch: bidirectional beetle antennae search candidates in the early phase (§3.2)
  multi_constraint: true  # switch: node selection by the multi-constraint objective (§3.3); off = nearest neighbour
  informed: true  # switch: informed-ellipsoid sampling and pruning after the first solution (§3.4)
  objective_cost: true  # switch: choose-parent and rewiring minimise the multi-constraint cost d·(1 + αR̄ + (1−α)M̄) (the cost the tree minimises); false = the objective only picks the node to expand (docs/planners.md)
