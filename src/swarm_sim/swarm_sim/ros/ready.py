"""A flight-stack node's start-up announcement: ``swarm_msgs/NodeReady`` on ``/swarm/ready``.

Every relay, controller and PID owns one :class:`ReadyAnnouncer`, made last in its constructor
(after its parameters, its model and every publisher and subscription). It checks the node's
side of the DDS graph on a steady timer until every topic the node reads has a publisher and
every topic it writes has a subscriber, then publishes one latched ``NodeReady`` and stops.
The simulator starts step 0 once every drone's relay, controller and PID is ready
(:class:`swarm_sim.core.lockstep.ReadyRoster`), in both clock modes: no PID waits for a
controller that is still importing PyTorch, and no drone's failsafe fires during start-up.
"""

import os
import time

from rclpy.clock import Clock, ClockType

from swarm_msgs.msg import NodeReady
from swarm_sim.ros import qos


#: How long a node waits for its peers before it says, once, which topics still lack one [s].
REPORT_AFTER_S = 10.0


def process_age_s():
    """Return the wall seconds since this process started (NaN where /proc cannot tell)."""
    try:
        with open('/proc/self/stat') as stat:
            fields = stat.read().rpartition(')')[2].split()
        started = int(fields[19]) / os.sysconf('SC_CLK_TCK')   # field 22: starttime
        return time.clock_gettime(time.CLOCK_BOOTTIME) - started
    except (OSError, ValueError, IndexError, AttributeError):
        return float('nan')


class ReadyAnnouncer:
    """Announces ``node`` on /swarm/ready once its ``reads`` have publishers, ``writes`` readers.

    ``role`` is one of :data:`swarm_sim.core.lockstep.FLIGHT_STACK`; topics are resolved in the
    node's namespace. ``ready`` tells whether the announcement went out.
    """

    def __init__(self, node, role, drone_id, reads=(), writes=(), check_s=0.05):
        self.node = node
        self.role = role
        self.drone_id = int(drone_id)
        self.reads = [node.resolve_topic_name(t) for t in reads]
        self.writes = [node.resolve_topic_name(t) for t in writes]
        self.ready = False
        self._since = time.monotonic()
        self._reported = False
        self._pub = node.create_publisher(NodeReady, '/swarm/ready', qos.LATCHED)
        self._timer = node.create_timer(check_s, self._check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def waiting_for(self):
        """Return the topics that still lack their peer, as short texts."""
        node = self.node
        return ([f'a publisher of {t}' for t in self.reads if node.count_publishers(t) == 0]
                + [f'a subscriber of {t}' for t in self.writes if node.count_subscribers(t) == 0])

    def _check(self):
        missing = self.waiting_for()
        if missing:
            if not self._reported and time.monotonic() - self._since > REPORT_AFTER_S:
                self._reported = True
                self.node.get_logger().info(
                    f'not ready after {REPORT_AFTER_S:g} s: waiting for {", ".join(missing)}')
            return
        self._timer.cancel()
        msg = NodeReady(node=self.node.get_fully_qualified_name(), role=self.role,
                        drone_id=self.drone_id, setup_s=process_age_s())
        msg.header.stamp = Clock().now().to_msg()   # the system clock, whatever use_sim_time
        self._pub.publish(msg)
        self.ready = True
        self.node.get_logger().info(f'ready ({msg.setup_s:.1f} s after the process started)')

    def destroy(self):
        """Stop checking (the node is being destroyed)."""
        self._timer.cancel()
