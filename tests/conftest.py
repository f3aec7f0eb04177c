"""System tests: they need the built workspace on the environment (run them via ./scripts/test)."""

import os
from pathlib import Path
import sys

import pytest


# The rclpy test helpers (swarm_testing) sit beside swarm_sim's tests, outside the package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'swarm_sim' / 'test'))


#: The marker of a test that runs alone, after the others (scripts/test's second phase).
SERIAL = ('serial: flies on the wall clock, or measures under a load it sets itself; '
          'scripts/test runs it alone, after the tests that run side by side')


def _worker_domain():
    """Give this pytest-xdist worker a ROS_DOMAIN_ID of its own (gw<K> takes the K-th id of
    SWARM_WORKER_DOMAIN_IDS, claimed by scripts/test), so two workers' graphs never meet."""
    worker = os.environ.get('PYTEST_XDIST_WORKER')
    if worker is None:
        return
    ids = os.environ.get('SWARM_WORKER_DOMAIN_IDS', '').split()
    index = int(worker.removeprefix('gw'))
    if index >= len(ids):
        raise pytest.UsageError(
            f'pytest-xdist worker {worker} has no ROS_DOMAIN_ID of its own '
            f'(SWARM_WORKER_DOMAIN_IDS holds {len(ids)}): run the system tests with '
            './scripts/test, which claims one per worker')
    os.environ['ROS_DOMAIN_ID'] = ids[index]


def pytest_configure(config):
    config.addinivalue_line('markers', SERIAL)
    _worker_domain()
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
