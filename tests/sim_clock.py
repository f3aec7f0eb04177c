"""The simulator's ``/clock``, followed by a probe node (helper of the system tests).

Start the probe before the swarm: one created once the swarm flies may need a DDS discovery
period (up to 3 s of wall time) to see its first ``/clock``, which in lockstep is many seconds
of sim time: a kill meant for 3 s of sim time landed at 10 s so.
"""

import threading
import time


class SimClock:
    """Context manager: a probe node spinning in a thread, ``now`` the newest sim time [s]."""

    def __init__(self):
        self.now = 0.0

    def __enter__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from swarm_sim.ros import qos

        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('sim_time_probe', context=self._context)
        self._node.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        return self

    def _spin(self):
        while self._running:
            self._executor.spin_once(timeout_sec=0.05)

    def _on_clock(self, msg):
        self.now = msg.clock.sec + msg.clock.nanosec * 1e-9

    def wait_for(self, seconds, timeout_s=120.0):
        """Block until sim time reaches ``seconds``; True if it did within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.now < seconds and time.monotonic() < deadline:
            time.sleep(0.002)
        return self.now >= seconds

    def __exit__(self, *exc):
        import rclpy

        self._running = False
        self._thread.join()
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.shutdown(context=self._context)
