# A small variant of the deployment: three drones, a sphere and a cylinder between them and
# the goal.  Units: metres, seconds, hertz.  Keys not given take the deployment defaults.

# Free text, shown in logs and summaries.
name: two_obstacles

# Number of drones (1..100); no start_positions given, so the thesis layout is used:
# (-1, 1.5), (-1, 1), (-1, 0.5).
n_drones: 3

# Flight altitude [m].
altitude: 0.6

# Goal [x, y] [m] and arrival radius [m] (auto: 0.75 m up to 5 drones, 0.75 sqrt(N / 5) beyond).
goal: [3.5, 0.5]
goal_tolerance: auto

# A sphere at flight altitude (its z is taken from `altitude` when only [x, y] is given) and
# a 1.5 m high pillar standing on the ground (z defaults to height / 2).
obstacles:
  - shape: sphere
    centre: [1.0, 1.5]
    radius: 0.4
  - shape: cylinder
    centre: [2.0, 0.2]
    radius: 0.3
    height: 1.5

# Arena bounds [min, max] per axis [m].
arena:
  x: [-3.0, 5.0]
  y: [-3.0, 4.0]
  z: [0.0, 2.5]

# Rates [Hz]: 240 / 40 = 6 physics steps per PID step, 40 / 5 = 8 PID steps per controller step.
physics_hz: 240
pid_hz: 40
ctrl_hz: 5

# Clock mode and the lockstep wait for missing commands [s, wall clock].
clock: lockstep
lockstep_timeout_s: 1.0

# Seed and episode length [s].
seed: 1
duration_s: 10.0

# Aerodynamic effects of the physics core, all off as in the thesis runs.
physics:
  ground_effect: false
  drag: false
  downwash: false
