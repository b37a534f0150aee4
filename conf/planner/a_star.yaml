# A* on a 26-connected 3-D task-space grid with lazy collision checks (seed baseline)
name: a_star
params:
  resolution: 0.02  # grid spacing in metres (task space only)
  connect_radius: null  # start/goal join the grid vertices within this distance; null = one cell diagonal
  heuristic_weight: 1.0  # weight of the Euclidean heuristic (1.0 = optimal on the grid)
