"""Command-line tools: bring-up (swarm_up), experiments, noise injection and the input flood."""
