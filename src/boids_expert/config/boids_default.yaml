# Boids expert, default preset: metres and seconds, tuned so that Crazyflie 2.x (CF2X) drones
# flying at 0.5 m in PyBullet can follow the demonstrations (thesis Chapter 3.3) in the
# deployment scenario of docs/design.md: 5 drones start at x = -1 m, y = -0.5..1.5 m (0.5 m apart),
# goal at (3, 3) m, one obstacle of radius 0.5 m at (1.5, 1.5) m between them, 12 s episodes,
# controller at 5 Hz. Collision thresholds of the deployed reward: 0.1294 m between drone
# centres, obstacle radius + 0.0897 m to an obstacle. With these numbers the 2048 x 35 default
# set (seed 0) keeps every pair and every obstacle clearance above those thresholds in all
# trajectories and brings 99.8 % of the swarms to the goal within 35 steps (7 s); over 60
# steps (12 s) the swarm comes to rest around the goal (the tests check >= 99 % and >= 95 %).
# Generator file layout: `boids:` is BoidsParams, `sampling:` is SamplingParams; every key is
# required and unknown keys are refused.

boids:
  # Comfort distance [m]. Chapter 3.3: the boid is a point, "size" is the distance it keeps
  # from other entities, so it must be much larger than the drone (0.06 m collision radius).
  # The demonstrations alone would be safe with 0.45 m, but flown through the PID (which
  # lags a 5 Hz setpoint: t90 0.3 s) two of the five deployment drones touched near the goal
  # (closest 0.121 m). With 0.5 m, the separation and alignment gains below, the flown
  # expert keeps 0.20 m in the deployment scenario with no collision, while 99.8 % of the
  # 512-trajectory check stay collision-free and 99.2 % reach the goal within 35 steps;
  # 0.55-0.6 m spread the settled swarm so wide that only 79-90 % count as arrived.
  size: 0.5
  # Neighbourhood radius [m]: covers a 5-9 drone formation 0.5 m apart (about 2 m across), so
  # alignment and cohesion see the nearby part of the swarm, not drones on the far side.
  neighbor_radius: 1.5
  # Speed limit [m/s]: a moderate cruise speed for a CF2X at 0.5 m altitude; it crosses the
  # ~5 m of the deployment scenario in about 5 s of the 7 s trajectory.
  max_speed: 1.0
  # Acceleration limit [m/s^2]: 2 m/s^2 needs a tilt of about 11 degrees, well inside the
  # CF2X's thrust-to-weight of 2.25, and consecutive 5 Hz setpoints differ by at most 0.4 m/s.
  max_acceleration: 2.0
  # Step [s]: 5 Hz, the demonstrations' and the deployed controller's rate (Table 3.2).
  dt: 0.2
  # Separation gain [m^2/s^2] on sum (p_i - p_j) / d^2 over neighbours (and obstacle
  # surfaces) closer than `size`: at 0.2 m from a neighbour it asks for
  # 3.0 * (1/0.2 - 1/0.5) = 9 m/s^2, far above max_acceleration, so it wins close in
  # (1.5 let the flown drones close to 0.12 m).
  separation_weight: 3.0
  # 1: the 1/d push between boids fades linearly to 0 at `size` instead of stopping
  # abruptly (the thesis's law, 0). Without the fade the swarm keeps jostling at 0.4-0.6 m/s
  # around the goal after 12 s; with it the drones come to rest (< 0.05 m/s) and hover.
  separation_taper: 1.0
  # Alignment gain [1/s] towards the neighbours' mean velocity: relative velocities decay
  # with a 1 s time constant, so a drone arriving behind the flock matches its speed
  # instead of running into it (0.5 s^-1 let that happen in flight).
  alignment_weight: 1.0
  # Cohesion gain [1/s^2] towards the neighbours' centroid: 0.2 m/s^2 per metre of offset
  # keeps the flock together after it splits around the obstacle, weaker than separation.
  cohesion_weight: 0.2
  # Goal-seeking gain [1/s] on (target velocity - velocity): a 0.5 s velocity time constant.
  # Inside the slow-down radius the goal acts as a spring of stiffness 2 * 1.0 / 1.0 = 2 s^-2
  # with damping 2 s^-1 (damping ratio 0.7): a lone boid stops with about 2 cm of overshoot.
  goal_weight: 2.0
  # Slow-down radius [m]: target speed falls linearly from max_speed to 0 inside 1 m.
  goal_slowdown_radius: 1.0
  # Gain [-] on the sideways steer that lets the straight path clear the obstacle by `size`;
  # 3 = three times the theoretical minimum, which leaves room for the neighbours' pushes
  # (with 2 and a 2 s look-ahead the 1st percentile of the closest approach to the surface
  # over 512 trajectories was 0.26 m, with these values 0.30 m).
  obstacle_weight: 3.0
  # Look-ahead [s]: react when the comfort margin of the obstacle is less than 2.5 s (2.5 m
  # at full speed) ahead: early enough for a gentle turn at 2 m/s^2.
  obstacle_horizon: 2.5

sampling:
  # Space dimension: 2 as in the thesis (the drones fly at constant altitude).
  dim: 2
  # Boids per trajectory: 5 as in the thesis training set; set a range (e.g. 5-9) to train
  # on padded variable-size swarms (Chapter 4.2).
  min_agents: 5
  max_agents: 5
  # One obstacle, as in the thesis training set and the deployment scenario.
  n_obstacles: 1
  # Goal box [m] (x, y): 4 m x 4 m around the deployment goal (3, 3).
  goal_low: [1.0, 1.0]
  goal_high: [5.0, 5.0]
  # Altitude range [m] of swarm centre and goal, used only with dim 3.
  altitude: [0.3, 1.0]
  # Distance [m] from the swarm centre to the goal: the deployment's is 4.7 m.
  start_distance: [4.0, 6.0]
  # Direction from swarm to goal [deg from +x]: the deployment's is 32 deg; the quarter
  # [0, 90] keeps starts south-west of the goal as in the deployment, varied.
  approach_angle_deg: [0.0, 90.0]
  # Start formation: random cells of a grid with 0.5 m pitch (the deployment's spacing),
  # jittered but never closer than 0.3 m (above the 0.1294 m collision distance), rotated.
  formation_spacing: 0.5
  formation_min_gap: 0.3
  # Initial speed [m/s] of each boid, random direction: the drones start at rest or drifting.
  initial_speed: [0.0, 0.3]
  # Obstacle centre at 45-70 % of the way from swarm to goal (deployment: 56 %) ...
  obstacle_fraction: [0.45, 0.7]
  # ... shifted sideways by up to 0.8 m (deployment: 0.48 m to the right) ...
  obstacle_offset: [-0.8, 0.8]
  # ... with a radius [m] around the deployment's 0.5 m.
  obstacle_radius: [0.3, 0.7]
