# Boids expert, thesis preset: the "Boids trajectories" column of thesis Table 3.2, in the
# thesis's own (unitless) units. Not flyable by a Crazyflie as is (10 units/s); use it to
# reproduce the thesis's demonstrations. Geometry other than Table 3.2 is our choice, scaled to
# those numbers so that the swarm reaches the goal within the 35 steps of a trajectory.
# `boids:` is BoidsParams, `sampling:` is SamplingParams; every key is required.

boids:
  # Agent size (radius) 1 unit, Table 3.2: the comfort distance kept from other entities.
  size: 1.0
  # Neighbourhood radius [units]: 10 agent sizes, the whole start formation (about 10 units).
  neighbor_radius: 10.0
  # Max speed 10 units per unit time, Table 3.2.
  max_speed: 10.0
  # Max acceleration 5 units per unit time^2, Table 3.2.
  max_acceleration: 5.0
  # Stepping frequency 5 Hz, Table 3.2.
  dt: 0.2
  # Separation gain [units^2/time^2]: 5 asks for the full 5 units/time^2 at one agent size.
  separation_weight: 5.0
  # 0: the thesis's plain 1/d push with a hard cut-off at `size`.
  separation_taper: 0.0
  # Alignment gain [1/time]: relative velocities decay with a 2 time-unit constant.
  alignment_weight: 0.5
  # Cohesion gain [1/time^2] towards the neighbours' centroid.
  cohesion_weight: 0.2
  # Goal-seeking gain [1/time]; with the slow-down radius below the goal acts as a spring of
  # stiffness 2 * 10 / 10 = 2 with damping 2 (damping ratio 0.7).
  goal_weight: 2.0
  # Slow-down radius [units]: the stopping distance v^2 / (2 a) = 10 units at full speed.
  goal_slowdown_radius: 10.0
  # Gain [-] on the sideways steer around the obstacle ahead: twice the minimum.
  obstacle_weight: 2.0
  # Look-ahead [time units]: react 2 time units (up to 20 units) before the comfort margin.
  obstacle_horizon: 2.0

sampling:
  # 2D boids, as in the thesis.
  dim: 2
  # 5 boids and 1 obstacle per trajectory: the thesis training set (Chapter 3.3).
  min_agents: 5
  max_agents: 5
  n_obstacles: 1
  # Goal box [units] (x, y).
  goal_low: [-10.0, -10.0]
  goal_high: [10.0, 10.0]
  # Altitude range [units], used only with dim 3.
  altitude: [0.0, 5.0]
  # Swarm-to-goal distance [units]: 2.5-4 time units of flight at 10 units per unit time.
  start_distance: [25.0, 40.0]
  # Any direction from swarm to goal [deg].
  approach_angle_deg: [-180.0, 180.0]
  # Start formation: grid pitch 2.5 units, boids never closer than 1.5 units (1.5 sizes).
  formation_spacing: 2.5
  formation_min_gap: 1.5
  # Initial speed [units/time], random direction.
  initial_speed: [0.0, 3.0]
  # Obstacle centre 40-70 % of the way from swarm to goal, up to 2 units off the line ...
  obstacle_fraction: [0.4, 0.7]
  obstacle_offset: [-2.0, 2.0]
  # ... with the obstacle size (radius) 1.5 units of Table 3.2.
  obstacle_radius: [1.5, 1.5]
