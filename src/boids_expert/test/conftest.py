"""The rclpy fixtures of swarm_testing, which sits beside swarm_sim's tests."""

from pathlib import Path
import sys


sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'swarm_sim' / 'test'))

pytest_plugins = ['swarm_testing']
