"""System tests: they need the built workspace on the environment (run them via ./scripts/test)."""

import os
from pathlib import Path
import sys

import pytest


# The rclpy test helpers (swarm_testing) sit beside swarm_sim's tests, outside the package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'swarm_sim' / 'test'))


def pytest_configure(config):
    try:
        from ament_index_python.packages import get_package_share_directory

        get_package_share_directory('swarm_sim')
    except Exception:  # noqa: BLE001 - any failure means the same thing here
        raise pytest.UsageError(
            'the workspace is not built or not sourced: run ./scripts/test') from None
    if 'ROS_DOMAIN_ID' not in os.environ:
        raise pytest.UsageError('ROS_DOMAIN_ID is not set: run ./scripts/test, which isolates '
                                'each run in a domain of its own')


pytest_plugins = ['swarm_testing']
