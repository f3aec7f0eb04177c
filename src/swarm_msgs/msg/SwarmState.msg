# Kinematic state of every drone of the swarm at one instant, as flat arrays (struct of arrays).
# Entry k of every array belongs to drone ids[k]; per-drone vectors are packed row-major, so the
# position of drone ids[k] is positions[3*k : 3*k + 3].

uint8 FLAG_ALIVE = 1      # the drone flies: its rotors are commanded (no motor timeout)
uint8 FLAG_COLLIDED = 2   # the drone has touched another drone, an obstacle or the ground
uint8 FLAG_AT_GOAL = 4    # the drone is within the goal tolerance
uint8 FLAG_FAILSAFE = 8   # its rotors follow its PID's failsafe (hold position), not a controller
uint8 FLAG_LATE_SETPOINT = 16  # its rotors follow an earlier control period's setpoint

std_msgs/Header header    # stamp: sim time of the state [s]; frame_id: world (ENU)
uint64 step               # PID step index of this state (the lockstep key)
int32[] ids               # drone ids (the i of /drone<i>)
float64[] positions       # 3 * len(ids): x, y, z of each drone in the world frame [m]
float64[] velocities      # 3 * len(ids): vx, vy, vz in the world frame [m/s]
float64[] orientations    # 4 * len(ids): attitude quaternion x, y, z, w [unitless]; may be empty
uint8[] flags             # len(ids): bitwise OR of the FLAG_* constants
uint32 world_version      # the /swarm/world version this state was simulated in
