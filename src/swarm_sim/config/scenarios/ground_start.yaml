# Five Crazyflies on the ground, rotors off, waiting to be commanded (swarm_up --mission,
# /all/takeoff, /swarm/fly_to): the open field of the missions. Units: metres, seconds, hertz.

name: ground_start
n_drones: 5
# The thesis layout at x = -1 (swarm_sim.core.scenario.default_start_positions).
start_positions:
  - [-1.0, 1.5]
  - [-1.0, 1.0]
  - [-1.0, 0.5]
  - [-1.0, 0.0]
  - [-1.0, -0.5]
# The drones stand on the ground until a take-off command (swarm_sim.core.command).
start_on_ground: true
# Flight altitude [m]: what a take-off without a height climbs to.
altitude: 0.5
# The goal before the first go_to: where the drones stand, so that they hover after take-off.
goal: [-1.0, 0.5]
goal_tolerance: auto
obstacles: []
arena:
  x: [-5.0, 5.0]
  y: [-4.0, 6.0]
  z: [0.0, 3.0]
physics_hz: 240
pid_hz: 40
ctrl_hz: 5
clock: lockstep
lockstep_timeout_s: 5.0
seed: 0
# Without a mission: the episode length [s sim time]; a mission ends when its last leg does.
duration_s: 12.0
