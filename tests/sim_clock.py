"""Sim time of a running swarm, read from its ``/clock`` (helper of the system tests)."""

import time


def wait_for_sim_time(seconds, timeout_s=120.0):
    """Block until the simulator's ``/clock`` reaches ``seconds`` [s sim time]; True if it did."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from swarm_sim import qos

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('sim_time_probe', context=context)
    now = [0.0]
    node.create_subscription(Clock, '/clock', lambda m: now.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), qos.CLOCK)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout_s
    try:
        while now[0] < seconds and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return now[0] >= seconds
