# The task: the goal, the obstacles, the arena and each drone's vertical flight plan. Published
# latched (reliable, transient local, depth 1) on /swarm/world, again whenever a command changes
# it (version + 1; every SwarmState names the version it was simulated in); per-obstacle and
# per-drone data as flat arrays.

uint8 SHAPE_SPHERE = 0
uint8 SHAPE_CYLINDER = 1  # vertical cylinder standing on the ground

# Kinds of a drone's vertical plan (swarm_sim.core.command.FlightPlans): a linear ramp of the
# altitude setpoint from (plan_t0, plan_z0) to (plan_t1, plan_z1), evaluated by its PID at each
# state's sim time. PLAN_TAKEOFF is flying once t >= t1; PLAN_LANDING is landed (rotors off)
# once t >= t1; PLAN_GROUND waits on the ground with its rotors off.
uint8 PLAN_GROUND = 0
uint8 PLAN_TAKEOFF = 1
uint8 PLAN_LANDING = 3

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
uint32 version                      # 0: the scenario's world; + 1 per command that changed it
uint8[] plan_kinds                  # per drone id: PLAN_*; empty: every drone flies at altitude
float64[] plan_t0                   # per drone id: ramp start [s sim time]
float64[] plan_t1                   # per drone id: ramp end [s sim time]
float64[] plan_z0                   # per drone id: altitude setpoint at plan_t0 [m]
float64[] plan_z1                   # per drone id: altitude setpoint from plan_t1 on [m]
