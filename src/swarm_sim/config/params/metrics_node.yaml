# Parameters of swarm_sim metrics_node, each at its default.
# Generated from swarm_sim.ros.nodes.metrics_node.MetricsNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run swarm_sim metrics_node --ros-args -r __ns:=/swarm --params-file metrics_node.yaml
#   ros2 run swarm_sim swarm_up --params-file metrics_node.yaml
#
# '/**/metrics' is the node called metrics in any namespace (swarm_up's /swarm/metrics). Keep the
# lines you change; an unknown name is an error. Under swarm_up, what the bring-up sets itself
# (scenario, drone count, clock, seed, rates, noise, model, filter, shield) wins over the file's
# values. See config/README.md.
/**/metrics:
  ros__parameters:
    # reward constants YAML; empty: the installed reward.yaml
    # string
    reward_config: ''
    # clock mode of the simulator
    # string; one of 'lockstep', 'realtime'
    clock: 'lockstep'
    # PID rate [Hz] (the rate of odom and /swarm/states)
    # int; range [1, 10000]
    pid_hz: 40
