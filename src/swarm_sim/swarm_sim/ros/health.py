"""A node's health: counted rejections, a watch on its input from the simulator, diagnostics.

Every node of the stack owns one :class:`Health`. It

- counts what the node rejects (``health.reject('cmd_vel', reason)``), with a rate-limited
  warning naming the topic and the reason, so a flood of garbage costs a counter increment and
  not a log line per message;
- watches one input that the simulator feeds at least every ``resend_s`` while it lives (odom,
  the swarm states): after ``silence_s`` of wall time without it the node says, once, that the
  simulator is silent (stopped or gone), and says so again when it is back. Silence, not the DDS
  graph: a killed process leaves its publishers in the graph until its lease runs out (20 s with
  Fast DDS's defaults);
- publishes ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) once a second: its counters
  as key/value pairs, WARN while its input is silent, so ``ros2 topic echo /diagnostics`` or any
  diagnostics aggregator sees every node's rejections.

Its timer runs on the steady clock: with ``use_sim_time`` a sim-time timer stops with the
simulator, which is what it must notice.
"""

from collections import Counter
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from swarm_sim.core.arrays import MessageError
from swarm_sim.core.guards import StampGate
from swarm_sim.core.lockstep import SilenceWatch
from swarm_sim.ros import qos
from swarm_sim.ros.codec import read_odometry


class Health:
    """Rejection counters, input watch and ``/diagnostics`` of one node."""

    def __init__(self, node, watch_topic=None, silence_s=1.0, check_s=0.1,
                 diagnostics_s=1.0, warn_every_s=2.0, clock_mode=None):
        self.node = node
        self.clock_mode = clock_mode  # 'lockstep' | 'realtime' | None (no check)
        self.clock_mismatch = None    # the error, once a mismatch was found
        self.counters = Counter()
        self.watch_topic = watch_topic
        self.watch = SilenceWatch(silence_s)   # on the clock of time.monotonic()
        self._last_warn = {}
        self._warn_every_s = warn_every_s
        self._diagnostics_s = diagnostics_s
        self._last_diagnostics = time.monotonic()
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', qos.EVENTS)
        self._timer = node.create_timer(check_s, self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def rejected(self):
        """Total of rejected messages, every topic together."""
        return sum(v for k, v in self.counters.items() if k.startswith('rejected '))

    def reject(self, topic, reason):
        """Count a rejected message on ``topic``; warn at most every ``warn_every_s``."""
        key = f'rejected {topic}'
        self.counters[key] += 1
        now = time.monotonic()
        if now - self._last_warn.get(key, -1e9) >= self._warn_every_s:
            self._last_warn[key] = now
            self.node.get_logger().warning(
                f'rejected {topic}: {reason} ({self.counters[key]} rejected so far)')

    def count(self, key, n=1):
        """Count an event that is not a rejection (late answers, resets, ...)."""
        self.counters[key] += n

    @property
    def silent(self):
        """Whether the watched input is silent now."""
        return self.watch.silent

    def fed(self):
        """Note that the watched input arrived."""
        if self.watch.fed(time.monotonic()):
            self.node.get_logger().info(f'{self.watch_topic} is back: the simulator runs again')

    def _on_timer(self):
        now = time.monotonic()
        silence = self.watch.check(now)
        if silence is not None:
            self.node.get_logger().warning(
                f'no {self.watch_topic} for {silence:.1f} s: the simulator '
                'stopped or is gone; holding the last command until it is back')
        if now - self._last_diagnostics >= self._diagnostics_s:
            self._last_diagnostics = now
            if self.clock_mode is not None and self.watch_topic is not None:
                self._check_clock_mode()
            self._publish(now)

    def _check_clock_mode(self):
        """Compare the watched topic's publishers with the node's clock mode, until one is seen."""
        publishers = self.node.get_publishers_info_by_topic(self.watch_topic)
        if not publishers:
            return
        mode = self.clock_mode
        self.clock_mode = None   # checked: once is enough
        theirs = clock_mode_of(p.qos_profile.reliability for p in publishers)
        if theirs is None or theirs == mode:
            return
        self.clock_mismatch = (
            f'{self.watch_topic} is published in clock mode {theirs} but this node runs '
            f"clock:={mode}, so no state reaches it in step: start it with '-p clock:={theirs}' "
            "(every node of a swarm needs the simulator's clock mode)")
        self.counters['clock mode mismatch'] = 1
        self.node.get_logger().error(self.clock_mismatch)

    def _publish(self, now):
        status = DiagnosticStatus(name=self.node.get_fully_qualified_name(),
                                  hardware_id='swarm_stack')
        status.level = DiagnosticStatus.WARN if self.silent else DiagnosticStatus.OK
        status.message = (f'no {self.watch_topic} for {self.watch.silent_for(now):.1f} s'
                          if self.silent else 'ok')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._pub.publish(msg)


def clock_mode_of(reliabilities):
    """Return the clock mode that state publishers of these reliabilities use, or None if mixed.

    The simulator and the relays publish state with ``qos.state_qos(mode)``: reliable in
    lockstep, best effort in real time.
    """
    from rclpy.qos import ReliabilityPolicy

    modes = {'lockstep' if r == ReliabilityPolicy.RELIABLE else 'realtime'
             for r in reliabilities}
    return modes.pop() if len(modes) == 1 else None


def admit_odometry(msg, gate, health, topic='odom'):
    """Decode an odom message (or its bytes) and order its stamp; (OdometryArrays, order)|None.

    A message that does not decode or whose stamp ``gate`` (a StampGate) rejects is counted
    on ``health`` and gives None; an admitted one feeds the watch on the simulator.
    """
    try:
        odom = read_odometry(msg)
    except MessageError as error:
        health.reject(topic, str(error))
        return None
    order = gate.check(odom.stamp_ns)
    if order in StampGate.REJECTED:
        health.reject(topic, f'stamp {odom.stamp_ns * 1e-9:.3f} s is {order}')
        return None
    health.fed()
    return odom, order
