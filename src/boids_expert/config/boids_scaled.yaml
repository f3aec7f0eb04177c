# Boids expert for larger swarms (the demonstrations of gnn_scaled): the default preset with two
# changes, for swarms of 3-15 drones that all gather at one goal. Every key not given here comes
# from the file named by `extends`.
#
# Flown through the PID in the deployment scenario (`ros2 run swarm_sim experiment scale
# --controllers boids:scaled`, noise 0), the default preset touches from N = 7 on (2, 3, 3, 5,
# 3, 10 contacts at N = 7-12): the drones arriving last press into the settled cluster and the
# goal spring squeezes it. Alignment 2 or a 1.5 m slow-down radius alone left 8 and 11 contacts
# over N = 5-12; the two below together gave none for N = 5-15, and their neighbours (alignment
# 2.5-3.5, slow-down 1.8-2.2 m) at most one over N = 5-15. The price: the goal takes about
# 6.8 s instead of 5.5 s, so gnn_scaled's demonstrations are 60 steps (12 s, --steps 60) long.
extends: default

boids:
  # Alignment gain [1/s]: relative velocities decay with a 0.33 s time constant (default 1 s),
  # so an arriving drone matches the settled cluster's (zero) velocity before it reaches it.
  alignment_weight: 3.0
  # Slow-down radius [m]: the target speed falls linearly to 0 inside 2 m (default 1 m): the
  # swarm arrives at half the speed, and the goal spring is half as stiff (1 s^-2), so it
  # squeezes a cluster of 12 less.
  goal_slowdown_radius: 2.0

sampling:
  # 3-15 boids per trajectory, padded and masked (gnn_scaled's training range).
  min_agents: 3
  max_agents: 15
