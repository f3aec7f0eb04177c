"""Per-drone PID node: own ``odom`` + ``cmd_vel`` -> ``motor_rpm``, at the PID rate.

A thin adapter over :class:`swarm_sim.core.pid.DronePid` for one drone (run one per namespace,
``ros2 run swarm_sim pid_node --ros-args -r __ns:=/drone0``). Every ``odom`` yields one
``MotorCommand`` stamped with that state's sim time and step. The horizontal velocity setpoint
comes from ``cmd_vel``; the altitude is held at the world's flight altitude; the yaw is held.
When ``/swarm/world`` carries flight plans (``swarm_sim.core.command``: take-off and landing
commands, a scenario that starts on the ground) the altitude setpoint is the drone's plan at
each state's sim time: on the ground and once landed the rotors stay off, while taking off or
landing the drone holds its horizontal position (where it was when the ramp began).

In lockstep mode, on controller ticks the PID waits for the ``cmd_vel`` stamped with the tick
(at most ``cmd_wait_timeout_s`` of wall time, and not at all while ``cmd_vel`` has no publisher;
at most ``first_tick_wait_s`` on step 0 and for a controller not discovered yet: DDS discovery
among many starting processes can miss its first announcements and take one 3 s announcement
period, and a controller that is up still waits for its first observation through the relay).
In realtime mode it waits so for step 0 only (the simulator starts the wall clock once every
drone answered step 0); later it waits at most ``realtime_cmd_wait_s`` (well inside the PID
period: the simulator applies the answer at its next step), and only while the controller is
sending (it sent the previous tick's setpoint): otherwise every new setpoint would act one PID
period late, which costs the demo's drones about 2 cm of obstacle clearance and 10 cm of final
centroid error per period of lag (measured in-process).

Failsafes: a setpoint older than ``setpoint_timeout_s`` of sim time means hover in place (hold
the position where the failsafe engaged); a non-finite setpoint, one faster than
``reject_speed`` or one stamped in the future is rejected, counted and logged (rate-limited),
never applied; the applied speed is clamped to ``max_speed``. Odometry that is not finite,
whose orientation is no unit quaternion, or whose stamp is stale or jumps more than a second
ahead is rejected and counted too (``/diagnostics``); sim time going back to 0 is a new
episode. After a second without odom the node says the simulator is silent.
"""

import time

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from swarm_msgs.msg import MotorCommand, World
from swarm_sim.core.arrays import MessageError
from swarm_sim.core.guards import PlanHold, SetpointGuard, StampGate
from swarm_sim.core.lockstep import CommandWait
from swarm_sim.core.pid import DronePid
from swarm_sim.ros import qos
from swarm_sim.ros.codec import MotorCommandWriter, read_flight_plans, read_velocity_setpoint
from swarm_sim.ros.health import admit_odometry, Health
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.params import (
    check_rates,
    declare,
    drone_id_from,
    DRONE_PARAMS,
    Param,
)
from swarm_sim.ros.ready import ReadyAnnouncer


class PidNode(Node):
    """Velocity-tracking DSL PID of one Crazyflie: odom + cmd_vel -> motor_rpm."""

    PARAMS = [
        *DRONE_PARAMS,
        Param('altitude', 0.0, "altitude to hold [m]; 0 takes the world's flight altitude",
              0.0, 100.0),
        Param('max_speed', 2.0, 'clamp of the applied horizontal speed setpoint [m/s]', 0.0,
              20.0),
        Param('reject_speed', 20.0, 'setpoints faster than this are rejected as absurd [m/s]',
              0.0, 1000.0),
        Param('setpoint_timeout_s', 0.5,
              'a setpoint older than this means hover in place [s sim time]', 0.0, 1e6),
        Param('cmd_wait_timeout_s', 3.0,
              "lockstep, and step 0 in realtime: longest wait for a tick's cmd_vel [s wall]",
              0.0, 600.0),
        Param('first_tick_wait_s', 10.0,
              'longest wait at start-up (step 0, and a controller not discovered yet; '
              'lockstep, and step 0 in realtime) [s wall]', 0.0, 600.0),
        Param('realtime_cmd_wait_s', 0.012,
              "realtime: longest wait on a controller tick for that tick's cmd_vel before "
              'answering with the setpoint in use [s wall]; 0: never wait', 0.0, 1.0),
        Param('wait_for_controller', True,
              'wait for the controller on ticks (false: fly without one, hovering)'),
    ]

    def __init__(self, **kwargs):
        super().__init__('pid', **kwargs)
        cfg = declare(self, self.PARAMS)
        check_rates(cfg['pid_hz'], cfg['ctrl_hz'])
        self.cfg = cfg
        self.drone_id = drone_id_from(self, cfg['drone_id'])
        self.lockstep = cfg['clock'] == 'lockstep'
        self.tick_ns = 1_000_000_000 // cfg['ctrl_hz']
        self.pid = DronePid(pid_hz=cfg['pid_hz'])
        self.altitude = cfg['altitude'] or None
        self.plan = None   # this drone's row of the world's FlightPlans
        self.plan_hold = PlanHold()   # holds x, y while taking off and landing
        self.late = 0
        self._stamps = StampGate(1_000_000_000, 1_000_000_000 // cfg['pid_hz'])
        self.guard = SetpointGuard(cfg['setpoint_timeout_s'], cfg['max_speed'])
        self._pending = None        # (stamp_ns, step, odom) waiting for its tick's cmd_vel
        self._last = None           # (stamp_ns, MotorCommand bytes) of the latest odom answered
        # How long a tick waits for its cmd_vel, and whether the controller is up or gone.
        self.wait = CommandWait(cfg['cmd_wait_timeout_s'], cfg['first_tick_wait_s'])
        state_qos = qos.state_qos(cfg['clock'])
        self.rpm_pub = self.create_publisher(MotorCommand, 'motor_rpm', qos.COMMAND)
        self._rpm_writer = MotorCommandWriter()   # publishes serialized commands
        # raw: the odometry arrives serialized and is decoded with struct (ros/codec.py)
        self.create_subscription(Odometry, 'odom', self._on_odom, state_qos, raw=True)
        self.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, qos.COMMAND)
        self._cmd_topic = self.resolve_topic_name('cmd_vel')
        self.health = Health(self, watch_topic=self.resolve_topic_name('odom'), silence_s=0.75,
                             clock_mode=cfg['clock'])
        self.create_subscription(World, '/swarm/world', self._on_world,
                                 qos.LATCHED_READER)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wait_timer = None   # realtime: one shot per tick, reset when a tick is pending
        self.create_timer(0.05, self._on_timer, clock=steady)
        if not self.lockstep and cfg['realtime_cmd_wait_s'] > 0:
            self._wait_timer = self.create_timer(cfg['realtime_cmd_wait_s'],
                                                 self._on_wait_timer, clock=steady)
            self._wait_timer.cancel()
        self.ready = ReadyAnnouncer(
            self, 'pid', self.drone_id, writes=['motor_rpm'],
            reads=['odom', 'cmd_vel'] if cfg['wait_for_controller'] else ['odom'])

    def _on_world(self, msg):
        if not self.cfg['altitude'] and np.isfinite(msg.altitude) and msg.altitude > 0:
            self.altitude = float(msg.altitude)
        try:
            plans = read_flight_plans(msg)
        except MessageError as error:
            return self.health.reject('/swarm/world', str(error))
        i = self.drone_id
        self.plan = None if plans is None or i >= len(plans.kind) else plans.drone(i)

    def _on_cmd(self, msg):
        try:
            t, v = read_velocity_setpoint(msg, self.cfg['reject_speed'])
        except MessageError as error:
            return self.health.reject('cmd_vel', str(error))
        if t % self.tick_ns:
            return self.health.reject('cmd_vel', f'stamped {t * 1e-9:.4f} s, not on a '
                                                 'controller tick')
        newest = self._last[0] if self._last else 0
        if self._pending:
            newest = max(newest, self._pending[0])
        if t > newest + self.tick_ns:
            return self.health.reject('cmd_vel', f'stamped {t * 1e-9:.3f} s, ahead of the '
                                                 f'newest odom ({newest * 1e-9:.3f} s)')
        # Stamp 0 while a later tick's setpoint is in use: a new episode's first command,
        # ahead of its odom. While tick 0's setpoint is still in use it is a copy of that one
        # (the controller re-sends it for each re-sent state 0 of the start-up handshake, and a
        # copy can land after the PID answered later steps; taken for a new episode it would
        # reset the PID mid-flight): the controller sends every copy before its next tick's
        # setpoint, and cmd_vel arrives in order.
        if t == 0 and self.guard.setpoint is not None and self.guard.setpoint[0] > 0:
            self._new_episode(t)
        elif self.guard.setpoint is not None and t < self.guard.setpoint[0]:
            return self.health.reject('cmd_vel', f'stamped {t * 1e-9:.3f} s, older than the '
                                                 'setpoint in use')
        self.wait.answered(time.monotonic())
        self.guard.set(t, v)
        if self._pending is not None and self._pending[0] == t:
            self._answer(*self._pending)

    def _on_odom(self, msg):
        admitted = admit_odometry(msg, self._stamps, self.health)
        if admitted is None:
            return
        odom, order = admitted
        t = odom.stamp_ns
        if order == StampGate.NEW_EPISODE:
            self._new_episode(t)   # sim time went back to 0: the simulator was reset
        if order == StampGate.DUPLICATE:
            if self._last is not None and self._last[0] == t:
                self.rpm_pub.publish(self._last[1])   # the simulator re-sent this step
                return
            if self._pending is not None and self._pending[0] == t:
                return   # still waiting for this tick's setpoint: the wait goes on
        step = round(t * self.cfg['pid_hz'] / 1e9)
        # Wait for a live controller, and at start-up for one not discovered yet; a controller
        # that was seen and is gone, or let a tick time out, is not waited for (the failsafe
        # takes over) until it sends a setpoint again.
        on_tick = t % self.tick_ns == 0 and self.cfg['wait_for_controller'] and (
            self.guard.setpoint is None or self.guard.setpoint[0] != t)
        # Lockstep, and step 0 in real time (the simulator starts the wall clock once every
        # drone answered it): wait as the lockstep timeouts allow.
        patient = self.lockstep or t == 0
        if patient:
            expect = self.wait.expects()
        else:   # realtime: only a controller that is sending, and never for long
            expect = self._wait_timer is not None and self.guard.setpoint is not None and \
                self.guard.setpoint[0] == t - self.tick_ns
        if on_tick and expect:
            self._pending = (t, step, odom)
            self.wait.begin(time.monotonic())
            if self._wait_timer is not None and not patient:
                self._wait_timer.reset()
            return
        self._answer(t, step, odom)

    @property
    def rejected(self):
        """Inputs rejected so far (odom and cmd_vel)."""
        return self.health.rejected

    def _new_episode(self, t):
        """Forget the previous episode (integrators, answers, setpoints stamped after ``t``)."""
        self._stamps.newest = t
        self.wait.answered()
        self.pid.reset()
        self.plan_hold = PlanHold()
        if self.guard.setpoint is not None and self.guard.setpoint[0] > t:
            self.guard = SetpointGuard(self.cfg['setpoint_timeout_s'], self.cfg['max_speed'])
        self._last = self._pending = None

    def _on_timer(self):
        if not self.lockstep and (self._pending is None or self._pending[0] != 0):
            return   # real time waits so on step 0 only; later ticks have the short wait timer
        now = time.monotonic()
        # Graph queries are not free (at 50 drones composed, every PID asking each 0.2 s was
        # 6.7 % of the flight's samples under py-spy): asked while a tick waits, or while no
        # controller is known to be up.
        if self.wait.check_due(now, waiting=self._pending is not None):
            self.wait.publishers(self.count_publishers(self._cmd_topic), now)
        if self._pending is None:
            return
        decision = self.wait.decide(now, self._pending[0])
        if decision == CommandWait.WAIT:
            return
        if decision == CommandWait.TIMED_OUT:
            self.get_logger().warning(
                f'no cmd_vel for {self._pending[0] * 1e-9:.3f} s within '
                f'{self.wait.limit_s(self._pending[0]):g} s '
                f"({'a controller seen' if self.wait.seen else 'no controller found'}): "
                'hovering on the failsafe, not waiting for the controller until it sends again')
        self.late += 1
        self.health.count('late answers')
        self._answer(*self._pending)

    def _on_wait_timer(self):
        self._wait_timer.cancel()
        if self._pending is not None:
            self.health.count('setpoints waited for in vain')
            self._answer(*self._pending)

    def _answer(self, t, step, odom):
        self._pending = None
        if self._wait_timer is not None:
            self._wait_timer.cancel()
        target = self.guard.target(t, odom.position[:2])
        altitude = self.altitude if self.altitude is not None else float(odom.position[2])
        if self.altitude is None:
            self.altitude = altitude
        motors = True
        if self.plan is not None:   # take-off, landing, on the ground
            t_s = t / 1e9
            steers = self.plan.steers(t_s)
            if not (steers and self.cfg['altitude']):   # a set altitude holds in flight
                altitude = self.plan.altitude(t_s)
            motors = self.plan.motors_on(t_s)
            target = self.plan_hold.target(steers, target, odom.position[:2])
            if not motors:
                self.pid.reset()
        rpm = self.pid.compute(odom.position.tolist(), odom.quaternion.tolist(),
                               odom.velocity.tolist(), target, altitude)
        if not motors:
            rpm = [0.0, 0.0, 0.0, 0.0]
        # What the rotors follow: this control period's setpoint, an earlier one (it did not
        # come in time), or the failsafe. The simulator flags it in the state, in sim time.
        if self.guard.holding:
            source = MotorCommand.SOURCE_FAILSAFE
        elif self.guard.setpoint[0] >= t - t % self.tick_ns:
            source = MotorCommand.SOURCE_CONTROLLER
        else:
            source = MotorCommand.SOURCE_LATE
        data = self._rpm_writer.pack(t, step, self.drone_id, rpm, source)
        self.rpm_pub.publish(data)
        self._last = (t, data)


def main(args=None):
    """Entry point of ``ros2 run swarm_sim pid_node``."""
    return run_node(PidNode, args, prog='swarm_sim pid_node')


if __name__ == '__main__':
    raise SystemExit(main())
