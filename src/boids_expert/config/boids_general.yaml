# Boids expert for the generalization benchmark (issue 17): the scaled preset's flocking rules
# (tuned for swarms of 3-15 at one goal), with initial conditions that cover what
# `ros2 run swarm_sim experiment generalization` flies (swarm_sim.core.procedural): any approach
# direction, 0 to 3 obstacles on and off the direct path, 3 to 12 drones. Only the keys below
# differ from the scaled preset (and, through it, from the default preset).
extends: scaled

sampling:
  # 3-12 boids per trajectory (padded and masked), as the benchmark draws N.
  min_agents: 3
  max_agents: 12
  # A count drawn per trajectory in [low, high]; absent obstacles are masked out.
  n_obstacles: [0, 3]
  # Goal box [m] (x, y): the benchmark's 4 m x 4 m around the origin.
  goal_low: [-2.0, -2.0]
  goal_high: [2.0, 2.0]
  # Any approach direction [deg from +x].
  approach_angle_deg: [0.0, 360.0]
  # Obstacles 30-75 % of the way from swarm to goal, up to 1.5 m to either side of the
  # direct path, radius 0.25-0.6 m (the benchmark's ranges; the benchmark also keeps
  # clearances between obstacles, starts and goal, which the demonstrations need not).
  obstacle_fraction: [0.3, 0.75]
  obstacle_offset: [-1.5, 1.5]
  obstacle_radius: [0.25, 0.6]
