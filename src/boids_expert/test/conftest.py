pytest_plugins = ['swarm_sim.testing']
