"""ROS-free cores: arrays, Crazyflie model, physics, PID, scenarios, noise, perception, safety.

Nothing here imports rclpy or a message package; the nodes (``swarm_sim.ros``), the in-process
runner (:mod:`swarm_sim.core.episode`) and training use the same code.
"""
