pytest_plugins = ['swarm_testing']
