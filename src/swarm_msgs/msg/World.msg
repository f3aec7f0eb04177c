# Static description of the task: the goal, the obstacles and the arena. Published latched
# (reliable, transient local, depth 1) on /swarm/world; per-obstacle data as flat arrays.

uint8 SHAPE_SPHERE = 0
uint8 SHAPE_CYLINDER = 1  # vertical cylinder standing on the ground

std_msgs/Header header              # stamp: sim time of publication [s]; frame_id: world
geometry_msgs/Point goal            # goal position [m]
float64 goal_tolerance              # a drone closer than this (planar) has reached the goal [m]
float64 altitude                    # flight altitude the drones hold [m]
float64[] obstacle_centres          # 3 * n: x, y, z of each obstacle centre [m]
float64[] obstacle_radii            # n: radius of each obstacle [m]
float64[] obstacle_heights          # n: height of cylinders [m]; 0 for spheres
uint8[] obstacle_shapes             # n: SHAPE_* of each obstacle
geometry_msgs/Point arena_min       # lower corner of the arena [m]
geometry_msgs/Point arena_max       # upper corner of the arena [m]
