# A six-leg mission for the ground_start scenario (swarm_up --scenario ground_start --mission
# six_legs): take off, fly to a goal, an obstacle appears on the way to the next one, fly on,
# hover, land. Legs and their keys: swarm_sim.core.mission (LEGS).
mission:
  - takeoff: {height: 0.5, duration: 2.0}
  - go_to: {goal: [2.0, 1.0], tolerance: 0.75, timeout: 20.0}
  - add_obstacle: {shape: cylinder, centre: [0.0, 2.0], radius: 0.3, height: 2.0}
  - go_to: {goal: [-1.0, 3.0], timeout: 20.0}
  - hold: {duration: 3.0}
  - land: {duration: 3.0}
