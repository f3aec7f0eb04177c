"""Training: demonstration data, imitation, DAgger, PPO, the RL environment and evaluation.

The controller node and the policy do not import this package (``tests/test_layers.py``).
"""
