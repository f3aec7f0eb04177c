# Task metrics of the swarm (thesis Eq. 4.1 / 4.2), published on /swarm/metrics per state.

std_msgs/Header header              # stamp: sim time of the state scored [s]
uint64 step                         # PID step index of that state
int32[] ids                         # drone ids; entry k of the per-drone arrays is drone ids[k]
float64[] reward                    # len(ids): reward r_i of Eq. 4.2 at this step [unitless]
float64[] cumulative_reward         # len(ids): r_i summed over the episode so far [unitless]
float64 episode_reward              # sum over time and drones divided by the drone count
float64[] goal_distance             # len(ids): planar distance of each drone to the goal [m]
uint32 drones_at_goal               # drones within the goal tolerance now
uint32 collisions                   # collisions counted in the episode so far
float64 min_pair_distance           # closest approach of any two drones so far [m]
float64 min_obstacle_clearance      # closest approach of any drone to an obstacle surface [m]
