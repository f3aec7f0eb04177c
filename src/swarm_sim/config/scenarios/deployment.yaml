# Thesis deployment scenario (Chapter 3.3 / 4): five Crazyflies fly from x = -1 m to a goal
# behind one spherical obstacle.  Units: metres, seconds, hertz.  Loaded by
# swarm_sim.core.scenario.load_scenario(); unknown keys are rejected.

# Free text, shown in logs and summaries.
name: deployment

# Number of drones (1..100).  `--drones N` overrides it; then the start positions below are
# replaced by the thesis layout for N drones (swarm_sim.core.scenario.default_start_positions).
n_drones: 5

# Start position [x, y] of each drone [m]; the thesis layout at x = -1.
start_positions:
  - [-1.0, 1.5]
  - [-1.0, 1.0]
  - [-1.0, 0.5]
  - [-1.0, 0.0]
  - [-1.0, -0.5]

# Flight altitude [m]: drones start hovering here and the PID holds it.
altitude: 0.5

# Goal [x, y] [m] and the radius [m] within which a drone counts as arrived; auto: the
# thesis's 0.75 m for up to 5 drones, beyond (--drones N) 0.75 sqrt(N / 5), the radius N drones
# fill at five drones' density (20 drones: 1.5 m). A number keeps that radius for any N.
goal: [3.0, 3.0]
goal_tolerance: auto

# Static obstacles.  shape: sphere | cylinder; centre: [x, y] or [x, y, z] [m]; radius [m];
# height [m] for cylinders only.  The sphere's centre is at the flight altitude, so it blocks
# the drones' plane with its full radius.
obstacles:
  - shape: sphere
    centre: [1.5, 1.5, 0.5]
    radius: 0.5

# Arena bounds [min, max] per axis [m]; start positions and the goal must lie inside.
arena:
  x: [-6.0, 6.0]
  y: [-4.0, 6.0]
  z: [0.0, 3.0]

# Rates [Hz]: physics steps, PID steps (physics_hz / pid_hz = 6 substeps) and controller
# steps (pid_hz / ctrl_hz = 8 PID steps, the 5 Hz of the Boids demonstrations).
physics_hz: 240
pid_hz: 40
ctrl_hz: 5

# lockstep: the simulator advances only when every drone's command for the step arrived
# (reproducible); realtime: paced by the wall clock, latest command wins.
clock: lockstep

# Wall-clock seconds the lockstep simulator waits for a missing command before it goes on
# with the drone's last rpm (counted as a late input). It only bounds the wait for a hung node
# (a drone whose PID is gone is not waited for); it must exceed the PID's wait for its
# controller (pid_node cmd_wait_timeout_s, 3 s) so a slow machine never changes a trajectory.
lockstep_timeout_s: 5.0

# Seed for everything random in the episode (noise relays, controllers).
seed: 0

# Episode length in simulated seconds.
duration_s: 12.0

# Optional aerodynamic effects of the physics core (gym-pybullet-drones' models), all off in
# the thesis runs.
physics:
  drag: false           # rotor drag against the body velocity
  ground_effect: false  # extra thrust close to the ground
  downwash: false       # wake of a drone pushing down on drones below it
