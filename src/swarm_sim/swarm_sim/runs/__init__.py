"""Running many episodes, without ROS: the layer between the core and the tools.

``tools`` (``experiment``) and training (``swarm_gnn_controller.training.dagger``) both use it:

- :mod:`.stats`: the statistics of the figures (t and Wilson 95 % intervals, shares);
- :mod:`.cluster`: episodes on a Ray cluster (``--ray``).

The flight itself is :func:`swarm_sim.core.episode.fly` (one episode of an
:class:`~swarm_sim.core.spec.EpisodeSpec`). This package imports neither ROS nor the tools
(.importlinter).
"""
