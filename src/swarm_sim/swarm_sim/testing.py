"""Test helpers shared by the packages' rclpy tests (pytest fixtures, spinning until a condition).

Import the fixtures into a package's ``test/conftest.py``::

    from swarm_sim.testing import ros_context  # noqa: F401
"""

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


@pytest.fixture
def ros_context():
    """Yield an initialised rclpy Context of its own, shut down after the test."""
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def executor(ros_context):
    """Yield a SingleThreadedExecutor on the test's own context."""
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        yield executor
    finally:
        executor.shutdown()


def spin_until(executor, condition, timeout_s=10.0):
    """Spin ``executor`` until ``condition()`` is true; return whether it became true in time."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.01)
    return condition()
