# Parameters of boids_expert boids_controller, each at its default.
# Generated from boids_expert.controller_node.BoidsControllerNode.PARAMS by
# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this
# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).
#
#   ros2 run boids_expert boids_controller --ros-args -r __ns:=/drone0 \
#       --params-file boids_controller.yaml
#   ros2 run swarm_sim swarm_up --params-file boids_controller.yaml
#
# '/**/controller' is the node called controller in any namespace (swarm_up's /droneN/controller).
# Keep the lines you change; an unknown name is an error. Under swarm_up, what the bring-up sets
# itself (scenario, drone count, clock, seed, rates, noise, model, filter, shield) wins over the
# file's values. See config/README.md.
/**/controller:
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
    # clip of the commanded horizontal speed [m/s]; 0 disables
    # float; range [0.0, 20.0]
    max_speed: 1.5
    # Kalman-filter the observations over time, assuming this noise sigma on the other drones'
    # positions [m] and velocities [m/s], the goal and the obstacles [m]
    # (swarm_sim.core.perception); 0: use them as they come
    # float; range [0.0, 100.0]
    filter_sigma: 0.0
    # the filter's model of the other drones' motion: cv, one constant-velocity Kalman filter; imm,
    # an interacting multiple model filter (manoeuvring, steady flight or hovering) whose
    # uncertainty follows the motion
    # string; one of 'cv', 'imm'
    filter_motion: 'cv'
    # safety shield (swarm_sim.core.safety): margin kept from the other drones' estimated centres
    # [m], widened by safety_sigmas standard deviations of the estimates; 0: no shield (0.25 is
    # what swarm_up --shield sets)
    # float; range [0.0, 10.0]
    safety_distance: 0.0
    # safety shield: the estimates' position standard deviations added to the margins
    # float; range [0.0, 10.0]
    safety_sigmas: 2.0
    # safety shield: closing speed allowed per metre outside a margin [1/s]
    # float; range [0.01, 100.0]
    safety_gain: 1.5
    # safety shield: margin kept from obstacle surfaces [m]
    # float; range [0.0, 10.0]
    safety_obstacle_distance: 0.3
    # safety shield: chance constraint, the largest probability allowed that a neighbour's true
    # centre is within contact of the drone at the next tick, given its estimate; sets the drone
    # margins (safety_distance at least); 0: the margins are safety_sigmas standard deviations with
    # the hand-over near the goal
    # float; range [0.0, 0.5]
    safety_epsilon: 0.0
    # safety shield (safety_epsilon 0 only): within this distance of the perceived goal the drone
    # margins use safety_handover_sigmas instead of safety_sigmas (back to those by twice the
    # distance), so a noisy swarm can pack at the goal [m]; 0: no hand-over
    # float; range [0.0, 100.0]
    safety_handover_radius: 0.75
    # safety shield: the standard deviations added to the drone margins near the goal
    # float; range [0.0, 10.0]
    safety_handover_sigmas: 1.0
    # safety shield (safety_epsilon 0 only): a drone may follow a neighbour flying away inside its
    # margin at the perceived speed less this share of the margin's sigmas in that velocity's
    # standard deviations; 0: at the perceived speed
    # float; range [0.0, 10.0]
    safety_credit_scale: 1.0
    # realtime: longest wait on a tick for the relay's observation of that tick before acting on
    # the newest one [s wall]; the observation takes one hop more than odom
    # float; range [0.0, 1.0]
    observation_wait_s: 0.05
    # Boids parameters: a preset (default, thesis, scaled, general, general_fast) or a generator
    # YAML path
    # string
    preset: 'default'
