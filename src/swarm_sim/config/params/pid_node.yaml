# Parameters of swarm_sim pid_node, each at its default.
# Generated from swarm_sim.ros.nodes.pid_node.PidNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run swarm_sim pid_node --ros-args -r __ns:=/drone0 --params-file pid_node.yaml
#   ros2 run swarm_sim swarm_up --params-file pid_node.yaml
#
# '/**/pid' is the node called pid in any namespace (swarm_up's /droneN/pid). Keep the lines you
# change; an unknown name is an error. Under swarm_up, what the bring-up sets itself (scenario,
# drone count, clock, seed, rates, noise, model, filter, shield) wins over the file's values. See
# config/README.md.
/**/pid:
  ros__parameters:
    # id of this drone; -1 takes it from the namespace /drone<i>
    # int; range [-1, 10000]
    drone_id: -1
    # clock mode of the simulator
    # string; one of 'lockstep', 'realtime'
    clock: 'lockstep'
    # PID rate [Hz] (the rate of odom and /swarm/states)
    # int; range [1, 10000]
    pid_hz: 40
    # controller rate [Hz]; must divide pid_hz
    # int; range [1, 1000]
    ctrl_hz: 5
    # altitude to hold [m]; 0 takes the world's flight altitude
    # float; range [0.0, 100.0]
    altitude: 0.0
    # clamp of the applied horizontal speed setpoint [m/s]
    # float; range [0.0, 20.0]
    max_speed: 2.0
    # setpoints faster than this are rejected as absurd [m/s]
    # float; range [0.0, 1000.0]
    reject_speed: 20.0
    # a setpoint older than this means hover in place [s sim time]
    # float; range [0.0, 1000000.0]
    setpoint_timeout_s: 0.5
    # lockstep, and step 0 in realtime: longest wait for a tick's cmd_vel [s wall]
    # float; range [0.0, 600.0]
    cmd_wait_timeout_s: 3.0
    # longest wait at start-up (step 0, and a controller not discovered yet; lockstep, and step 0
    # in realtime) [s wall]
    # float; range [0.0, 600.0]
    first_tick_wait_s: 10.0
    # realtime: longest wait on a controller tick for that tick's cmd_vel before answering with the
    # setpoint in use [s wall]; 0: never wait
    # float; range [0.0, 1.0]
    realtime_cmd_wait_s: 0.012
    # wait for the controller on ticks (false: fly without one, hovering)
    # bool
    wait_for_controller: true
