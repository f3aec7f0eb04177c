# A node of a drone's flight stack is ready to fly, on /swarm/ready (reliable, transient local:
# the simulator and the bring-up get every node's message, however late they join).
# Ready: set up (parameters read; a controller's model loaded) and connected (every topic it
# reads has a publisher, every topic it writes a subscriber, as its side of DDS discovery
# sees them). The simulator starts step 0 once every drone's relay, controller and PID is ready.

std_msgs/Header header   # stamp: wall time (system clock) when the node became ready
string node              # fully qualified node name, e.g. /drone3/controller
string role              # relay | controller | pid
int32 drone_id           # the i of /drone<i>
float64 setup_s          # [s wall] from the start of the node's process to ready
