# Parameters of swarm_sim sim_node, each at its default.
# Generated from swarm_sim.ros.nodes.sim_node.SimNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run swarm_sim sim_node --ros-args --params-file sim_node.yaml
#   ros2 run swarm_sim swarm_up --params-file sim_node.yaml
#
# '/**/sim' is the node called sim in any namespace (swarm_up's /sim). Keep the lines you change;
# an unknown name is an error. Under swarm_up, what the bring-up sets itself (scenario, drone
# count, clock, seed, rates, noise, model, filter, shield) wins over the file's values. See
# config/README.md.
/**/sim:
  ros__parameters:
    # scenario YAML: a file path, or the name of one installed with swarm_sim
    # string
    scenario: 'deployment'
    # number of drones; 0 keeps the scenario's
    # int; range [0, 100]
    n_drones: 0
    # clock mode; empty keeps the scenario's
    # string; one of '', 'lockstep', 'realtime'
    clock: ''
    # episode seed; -1 keeps the scenario's
    # int; range [-1, 2147483647]
    seed: -1
    # episode length [s sim time]; 0 keeps the scenario's
    # float; range [0.0, 1000000.0]
    duration_s: 0.0
    # lockstep: longest wait for a drone's command [s wall]; 0 keeps the scenario's
    # float; range [0.0, 600.0]
    lockstep_timeout_s: 0.0
    # longest wait for the commands of step 0, while the nodes may still be discovering each other
    # (above the PID node's first_tick_wait_s) [s wall]; in realtime the wall clock starts after it
    # float; range [0.0, 600.0]
    first_step_timeout_s: 15.0
    # lockstep, and step 0 in realtime: re-publish the current state after this long without
    # progress [s wall]
    # float; range [0.01, 60.0]
    resend_s: 0.2
    # wait at most this long for every drone's flight stack to be ready before step 0 (ready_roles
    # on /swarm/ready, each PID connected) [s wall]; past it the episode starts anyway and the
    # drones not ready fly on their PIDs' failsafe (FLAG_FAILSAFE in the states); -1: 30 s + 3 s
    # per drone
    # float; range [-1.0, 3600.0]
    startup_timeout_s: -1.0
    # comma-separated roles of each drone's flight stack that step 0 waits for
    # (swarm_msgs/NodeReady on /swarm/ready; some of relay, controller, pid); empty: none, only
    # each PID's motor_rpm publisher
    # string
    ready_roles: 'relay,controller,pid'
    # start-up: wait until each /drone<i>/odom has this many subscribers
    # int; range [0, 100]
    min_odom_subscribers: 1
    # start-up: wait until /swarm/states has this many subscribers
    # int; range [0, 100000]
    min_state_subscribers: 0
    # stop the rotors of a drone whose last command is older than this [s sim time]
    # float; range [0.0, 1000000.0]
    motor_timeout_s: 0.5
    # realtime: sim speed relative to the wall clock
    # float; range [0.01, 100.0]
    realtime_factor: 1.0
    # /clock publication rate [Hz]; 0: every PID step. Nodes read no time from their clocks for
    # control, so a lower rate only coarsens log stamps and saves every node a callback per step
    # int; range [0, 10000]
    clock_hz: 0
    # open the PyBullet GUI (needs a display)
    # bool
    gui: false
    # mission YAML to fly (swarm_sim.core.mission): a file path, or the name of one installed with
    # swarm_sim; the episode ends with its last leg; empty: none
    # string
    mission: ''
    # run until the node is stopped, ignoring the episode length: command the swarm with
    # /all/takeoff, /swarm/fly_to, /swarm/goal, ...
    # bool
    until_stopped: false
    # also serve /drone<i>/takeoff and /drone<i>/land (two services per drone)
    # bool
    per_drone_commands: true
