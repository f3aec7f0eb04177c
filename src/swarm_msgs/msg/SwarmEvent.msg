# Something discrete that happened in the simulation, published on /swarm/events.

uint8 COLLISION_DRONE_DRONE = 1     # drone_id touched drone other_id
uint8 COLLISION_DRONE_OBSTACLE = 2  # drone_id touched obstacle other_id (index in World)
uint8 COLLISION_GROUND = 3          # drone_id touched the ground
uint8 GOAL_REACHED = 4              # drone_id entered the goal tolerance for the first time
uint8 LATE_INPUT = 5                # lockstep timed out waiting for drone_id's motor command
uint8 EPISODE_END = 6               # the episode is over (time limit, reset or shutdown)
uint8 EPISODE_START = 7             # a new episode began (start-up or reset)
uint8 COMMAND = 8                   # a command took effect (detail: which; swarm_sim.ros.commands)
uint8 COMMAND_REJECTED = 9          # a command was rejected (detail: which, and why)
uint8 LEG_END = 10                  # a mission leg ended (detail: its result as JSON)

std_msgs/Header header    # stamp: sim time of the event [s]
uint64 step               # PID step index of the event
uint8 kind                # one of the constants above
int32 drone_id            # the drone concerned; -1 for swarm-wide events
int32 other_id            # the other drone or the obstacle index; -1 when not applicable
string detail             # human-readable detail, may be empty
