"""PyBullet Crazyflie swarm simulator, velocity PID, noise relay, metrics and bring-up.

Three layers, each importing only the ones below it (``tests/test_layers.py`` enforces it):

- ``swarm_sim.core``: ROS-free physics, PID, scenarios, noise, perception, safety, reward and the
  per-drone control pipeline, with the in-process episode runner;
- ``swarm_sim.ros``: message codecs, QoS, parameters, health, recording, and the nodes;
- ``swarm_sim.tools``: the command-line tools that bring up and drive the graph.
"""
