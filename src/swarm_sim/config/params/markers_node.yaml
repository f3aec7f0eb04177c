# Parameters of swarm_sim markers_node, each at its default.
# Generated from swarm_sim.ros.nodes.markers_node.MarkersNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run swarm_sim markers_node --ros-args -r __ns:=/swarm --params-file markers_node.yaml
#   ros2 run swarm_sim swarm_up --params-file markers_node.yaml
#
# '/**/markers' is the node called markers in any namespace (swarm_up's /swarm/markers). Keep the
# lines you change; an unknown name is an error. Under swarm_up, what the bring-up sets itself
# (scenario, drone count, clock, seed, rates, noise, model, filter, shield) wins over the file's
# values. See config/README.md.
/**/markers:
  ros__parameters:
    # clock mode of the simulator
    # string; one of 'lockstep', 'realtime'
    clock: 'lockstep'
    # PID rate [Hz] (the rate of odom and /swarm/states)
    # int; range [1, 10000]
    pid_hz: 40
    # controller rate [Hz]; must divide pid_hz
    # int; range [1, 1000]
    ctrl_hz: 5
    # drone whose perception (after its relay and filter) is drawn; -1: none
    # int; range [-1, 10000]
    perceived_drone: 0
    # that drone's controller filter sigma (as its controller's filter_sigma) [m, m/s]; 0: no
    # filter
    # float; range [0.0, 100.0]
    filter_sigma: 0.0
    # that drone's controller filter motion model (as its controller's filter_motion)
    # string; one of 'cv', 'imm'
    filter_motion: 'cv'
    # shield margin drawn around the perceived drones' centres [m] (as the controllers'
    # safety_distance)
    # float; range [0.0, 10.0]
    safety_distance: 0.25
    # standard deviations of the estimates added to the drawn margins
    # float; range [0.0, 10.0]
    safety_sigmas: 2.0
    # margin drawn outside the perceived obstacle surfaces [m]
    # float; range [0.0, 10.0]
    safety_obstacle_distance: 0.3
    # shield chance constraint (as the controllers' safety_epsilon); 0: the sigma margins
    # float; range [0.0, 0.5]
    safety_epsilon: 0.0
    # shield hand-over radius around the perceived goal [m]
    # float; range [0.0, 100.0]
    safety_handover_radius: 0.75
    # standard deviations within the hand-over radius
    # float; range [0.0, 10.0]
    safety_handover_sigmas: 1.0
    # length of the trails [s sim time]
    # float; range [0.0, 600.0]
    trail_s: 4.0
