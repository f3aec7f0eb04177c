"""Test helpers shared by the packages' rclpy tests (pytest fixtures, spinning until a condition).

Import the fixtures into a package's ``test/conftest.py``::

    from swarm_testing import ros_context  # noqa: F401

Loading it also loads the ``swarm`` Hypothesis profile: derandomised (the examples follow from
each test's source, so a run repeats on any machine and a failure reproduces), no example
database (nothing written next to the sources), no deadline (this machine's speed varies). Set
``SWARM_HYPOTHESIS_PROFILE=explore`` for a random search that looks for new counterexamples.
"""

import os
import time

from hypothesis import settings
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


settings.register_profile('swarm', max_examples=200, deadline=None, derandomize=True,
                          database=None, print_blob=True)
settings.register_profile('explore', parent=settings.get_profile('swarm'), derandomize=False)
settings.load_profile(os.environ.get('SWARM_HYPOTHESIS_PROFILE', 'swarm'))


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


def write_scenario(tmp_path, starts, duration=2.0, **extra):
    """Write a lockstep scenario with drones at ``starts`` ([[x, y], ...]); return its path."""
    lines = [f'n_drones: {len(starts)}', f'start_positions: {starts}', 'altitude: 0.5',
             'goal: [3.0, 3.0]', f'duration_s: {duration}', 'clock: lockstep',
             'lockstep_timeout_s: 0.3']
    lines += [f'{k}: {v}' for k, v in extra.items()]
    path = tmp_path / 'scenario.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return str(path)


def sample_world():
    """Return the deployment scenario's world as :class:`WorldArrays` (for tests)."""
    import numpy as np

    from swarm_sim.core.arrays import WorldArrays

    return WorldArrays(
        goal=np.array([3.0, 3.0, 0.5]), goal_tolerance=0.75, altitude=0.5,
        obstacle_centres=np.array([[1.5, 1.5, 0.5]]), obstacle_radii=np.array([0.5]),
        obstacle_heights=np.zeros(1), obstacle_shapes=np.zeros(1, np.uint8),
        arena_min=np.array([-5.0, -5.0, 0.0]), arena_max=np.array([6.0, 6.0, 3.0]))


def controller_round_trip(node, context, executor, drone_id, position, velocity, stamp_ns):
    """Feed a controller node one tick (odom + observed states + world); return its command.

    ``position``/``velocity`` (N, 3) of drones 0..N-1 (the truth, seen without noise). Returns
    ``(cmd_vel message, policy inputs)``: the inputs are the ``policy.command`` arguments the
    node should have used, so a test can compare with the policy called directly.
    """
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    import numpy as np

    from swarm_msgs.msg import SwarmState, World
    from swarm_sim.core.pipeline import policy_inputs
    from swarm_sim.core.view import DroneView
    from swarm_sim.ros import qos
    from swarm_sim.ros.codec import fill_swarm_state, fill_world

    world = sample_world()
    ns = f'/drone{drone_id}'
    probe = rclpy.create_node('controller_probe', context=context)
    commands = []
    probe.create_subscription(TwistStamped, f'{ns}/cmd_vel', commands.append, qos.COMMAND)
    publishers = [probe.create_publisher(kind, f'{ns}/{topic}', qos.LOCKSTEP_STATE)
                  for kind, topic in ((World, 'observed_world'),
                                      (SwarmState, 'observed_states'), (Odometry, 'odom'))]
    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    p, v = odom.pose.pose.position, odom.twist.twist.linear
    p.x, p.y, p.z = position[drone_id]
    v.x, v.y, v.z = velocity[drone_id]
    seconds = stamp_ns * 1e-9
    ids = np.arange(len(position))
    messages = [fill_world(World(), seconds, world),
                fill_swarm_state(SwarmState(), 0, seconds, ids, position, velocity,
                                 np.ones(len(ids), np.uint8)), odom]
    for message in messages[:2]:
        message.header.stamp = odom.header.stamp
    executor.add_node(node)
    executor.add_node(probe)

    def publish():
        for publisher, message in zip(publishers, messages, strict=True):
            publisher.publish(message)
        return bool(commands)

    try:
        if not spin_until(executor, publish, timeout_s=10.0):
            raise AssertionError(f'{ns}/controller published no cmd_vel')
    finally:
        executor.remove_node(probe)
        executor.remove_node(node)
        probe.destroy_node()
    own = np.array([*position[drone_id, :2], *velocity[drone_id, :2]])
    view = DroneView.exact(own, ids, position, world.obstacle_centres, world.obstacle_radii,
                           velocity=velocity, goal=world.goal)
    return commands[0], policy_inputs(drone_id, view)
