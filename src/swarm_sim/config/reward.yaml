# Reward of thesis Eq. 4.1 / 4.2 with the constants of the thesis's own code.
#   r_g(d) = gamma / (d + alpha) + beta      goal term, d = planar distance to the goal [m]
#   r_d(d) = -collision_cost if d < drone_collision_distance else -rho * d
#                                            per other drone, d = 3D centre distance [m]
#   r_o(d) = -collision_cost if d < obstacle_radius + obstacle_margin else 0
#                                            d = planar distance to the obstacle centre [m]
#   r_i = r_o + r_g + sum_j r_d(d_ij);  episode score = sum over time and drones / N
reward:
  gamma: 1.0
  alpha: 0.5                        # [m]
  beta: -0.16
  rho: 0.01                         # [1/m]
  collision_cost: 10.0
  drone_collision_distance: 0.1294  # [m] 2 x the CF2X's effective radius
  obstacle_margin: 0.0897           # [m] added to the obstacle radius
  reward_hz: 5.0                    # [Hz] one reward per controller decision (dt = 0.2 s)
