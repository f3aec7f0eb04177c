"""The ROS 2 layer: message codecs, QoS, typed parameters, health, node start-up, recording.

The nodes themselves are in :mod:`swarm_sim.ros.nodes`; each is a thin adapter over the cores.
"""
