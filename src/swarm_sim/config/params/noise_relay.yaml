# Parameters of swarm_sim noise_relay, each at its default.
# Generated from swarm_sim.ros.nodes.noise_relay_node.NoiseRelayNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run swarm_sim noise_relay --ros-args -r __ns:=/drone0 --params-file noise_relay.yaml
#   ros2 run swarm_sim swarm_up --params-file noise_relay.yaml
#
# '/**/noise_relay' is the node called noise_relay in any namespace (swarm_up's
# /droneN/noise_relay). Keep the lines you change; an unknown name is an error. Under swarm_up,
# what the bring-up sets itself (scenario, drone count, clock, seed, rates, noise, model, filter,
# shield) wins over the file's values. See config/README.md.
/**/noise_relay:
  ros__parameters:
    # id of this drone; -1 takes it from the namespace /drone<i>
    # int; range [-1, 10000]
    drone_id: -1
    # seed of the noise (combined with the drone id)
    # int; range [0, 2147483647]
    seed: 0
    # clock mode of the simulator
    # string; one of 'lockstep', 'realtime'
    clock: 'lockstep'
    # PID rate [Hz] (the rate of odom and /swarm/states)
    # int; range [1, 10000]
    pid_hz: 40
    # publication rate [Hz] (the controller rate); divides pid_hz
    # int; range [1, 1000]
    publish_hz: 5
    # noise on the other drones' positions [m]
    # float; range [0.0, 100.0]; settable at run time
    position_sigma: 0.0
    # noise on the other drones' velocities [m/s]
    # float; range [0.0, 100.0]; settable at run time
    velocity_sigma: 0.0
    # noise on the goal position [m]
    # float; range [0.0, 100.0]; settable at run time
    goal_sigma: 0.0
    # noise on the obstacle centres [m]
    # float; range [0.0, 100.0]; settable at run time
    obstacle_sigma: 0.0
    # 'gaussian': x + N(0, sigma^2); 'uniform': x * (1 + U(-sigma, sigma)) (thesis code)
    # string; one of 'gaussian', 'uniform'; settable at run time
    model: 'gaussian'
    # probability that a drone's observation is not refreshed
    # float; range [0.0, 1.0]; settable at run time
    dropout: 0.0
    # publications between observation and delivery
    # int; range [0, 1000]; settable at run time
    delay_steps: 0
