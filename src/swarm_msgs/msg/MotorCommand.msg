# Rotor speeds for one drone, from its PID node to the simulator.

std_msgs/Header header    # stamp: sim time of the state the command was computed from [s]
uint64 step               # PID step index of that state (the lockstep key)
int32 drone_id            # the i of /drone<i>
float64[4] rpm            # rotor speeds of motors 0..3 [rev/min], clipped to the motor range
