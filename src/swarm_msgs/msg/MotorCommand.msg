# Rotor speeds for one drone, from its PID node to the simulator.

std_msgs/Header header    # stamp: sim time of the state the command was computed from [s]
uint64 step               # PID step index of that state (the lockstep key)
int32 drone_id            # the i of /drone<i>
float64[4] rpm            # rotor speeds of motors 0..3 [rev/min], clipped to the motor range

# What the rotor speeds follow (the controller's setpoint, or the PID's own failsafe):
uint8 SOURCE_CONTROLLER = 0   # the controller's setpoint of this control period
uint8 SOURCE_LATE = 1         # an earlier period's setpoint: this period's did not come in time
uint8 SOURCE_FAILSAFE = 2     # no setpoint for setpoint_timeout_s (or none yet): holding position
uint8 source
