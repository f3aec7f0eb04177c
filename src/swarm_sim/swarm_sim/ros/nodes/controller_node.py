"""Per-drone controller node, generic over the policy (GNN or Boids baseline).

Subscribes the drone's own ``odom`` (perceived perfectly) and the relay's ``observed_states`` and
``observed_world``; on every controller tick (sim time a multiple of ``1 / ctrl_hz``) it asks the
policy for a velocity setpoint and publishes ``cmd_vel`` (``geometry_msgs/TwistStamped``, world
frame, stamped with the tick's sim time).

In lockstep mode the tick waits until the observation stamped with the same sim time arrived, so
the command depends only on that step's data; in realtime mode it waits for it at most
``observation_wait_s``, then acts on the newest observation (acting at once on the previous
tick's would make every decision one controller period stale: the observation comes through the
relay, a hop behind odom).
With ``filter_sigma`` > 0 the observations go through a Kalman filter first
(:class:`swarm_sim.core.perception.ObservationFilter`); with ``safety_distance`` > 0 the policy's
command goes through the safety shield last (:mod:`swarm_sim.core.safety`). Other drones without
``FLAG_ALIVE`` (rotors stopped: a dead flight stack) are left out of the swarm the policy sees.
Inputs that do not decode (non-finite, lengths that do not match the ids, stale or far-future
stamps) are rejected and counted (``/diagnostics``); a second without odom is reported.
A policy is any object with ``command(own, others, others_mask, goal, obstacles, obstacle_radii)``
over a leading batch axis (see :class:`boids_expert.boids.BoidsPolicy`,
:class:`swarm_gnn_controller.policy.GnnPolicy`).
"""

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from swarm_msgs.msg import SwarmState, World
from swarm_sim.core.arrays import MessageError
from swarm_sim.core.guards import IdGuard, StampGate
from swarm_sim.core.noise import Observation
from swarm_sim.core.perception import MOTIONS
from swarm_sim.core.pipeline import DronePipeline
from swarm_sim.core.safety import SafetyParams
from swarm_sim.core.spec import safety_from_parameters
from swarm_sim.ros import qos
from swarm_sim.ros.codec import read_swarm_state, read_world, stamp_to_ns
from swarm_sim.ros.health import admit_odometry, Health
from swarm_sim.ros.params import (
    check_rates,
    declare,
    drone_id_from,
    DRONE_PARAMS,
    Param,
)
from swarm_sim.ros.ready import ReadyAnnouncer


COMMON_PARAMS = [
    *DRONE_PARAMS,
    Param('max_speed', 1.5, 'clip of the commanded horizontal speed [m/s]; 0 disables', 0.0,
          20.0),
    Param('filter_sigma', 0.0,
          'Kalman-filter the observations over time, assuming this noise sigma on the other '
          "drones' positions [m] and velocities [m/s], the goal and the obstacles [m] "
          '(swarm_sim.core.perception); 0: use them as they come', 0.0, 100.0),
    Param('filter_motion', 'cv',
          "the filter's model of the other drones' motion: cv, one constant-velocity Kalman "
          'filter; imm, an interacting multiple model filter (manoeuvring, steady flight or '
          'hovering) whose uncertainty follows the motion', choices=MOTIONS),
    Param('safety_distance', 0.0,
          "safety shield (swarm_sim.core.safety): margin kept from the other drones' estimated "
          'centres [m], widened by safety_sigmas standard deviations of the estimates; '
          '0: no shield (0.25 is what swarm_up --shield sets)', 0.0, 10.0),
    Param('safety_sigmas', SafetyParams.sigmas,
          "safety shield: the estimates' position standard deviations added to the margins",
          0.0, 10.0),
    Param('safety_gain', SafetyParams.gain,
          'safety shield: closing speed allowed per metre outside a margin [1/s]', 0.01, 100.0),
    Param('safety_obstacle_distance', SafetyParams.obstacle_distance,
          'safety shield: margin kept from obstacle surfaces [m]', 0.0, 10.0),
    Param('safety_epsilon', SafetyParams.epsilon,
          'safety shield: chance constraint, the largest probability allowed that a '
          "neighbour's true centre is within contact of the drone at the next tick, given "
          'its estimate; sets the drone margins (safety_distance at least); 0: the margins are '
          'safety_sigmas standard deviations with the hand-over near the goal', 0.0, 0.5),
    Param('safety_handover_radius', SafetyParams.handover_radius,
          'safety shield (safety_epsilon 0 only): within this distance of the perceived goal '
          'the drone margins use safety_handover_sigmas instead of safety_sigmas (back to '
          'those by twice the distance), so a noisy swarm can pack at the goal [m]; 0: no '
          'hand-over', 0.0, 100.0),
    Param('safety_handover_sigmas', SafetyParams.handover_sigmas,
          'safety shield: the standard deviations added to the drone margins near the goal',
          0.0, 10.0),
    Param('safety_credit_scale', SafetyParams.credit_scale,
          'safety shield (safety_epsilon 0 only): a drone may follow a neighbour flying away '
          "inside its margin at the perceived speed less this share of the margin's sigmas "
          "in that velocity's standard deviations; 0: at the perceived speed", 0.0, 10.0),
    Param('observation_wait_s', 0.05,
          "realtime: longest wait on a tick for the relay's observation of that tick before "
          'acting on the newest one [s wall]; the observation takes one hop more than odom',
          0.0, 1.0),
]


class ControllerNode(Node):
    """Base of the per-drone controllers; subclasses give ``PARAMS`` and ``make_policy``."""

    PARAMS = COMMON_PARAMS

    def __init__(self, name='controller', **kwargs):
        super().__init__(name, **kwargs)
        cfg = declare(self, self.PARAMS)
        check_rates(cfg['pid_hz'], cfg['ctrl_hz'])
        self.cfg = cfg
        self.drone_id = drone_id_from(self, cfg['drone_id'])
        self.lockstep = cfg['clock'] == 'lockstep'
        self.tick_ns = 1_000_000_000 // cfg['ctrl_hz']
        self.policy = self.make_policy(cfg)
        self.safety = safety_from_parameters(cfg, horizon_s=1.0 / cfg['ctrl_hz'])
        self.pipeline = DronePipeline(self.drone_id, self.policy, cfg['filter_sigma'],
                                      self.safety, cfg['max_speed'],
                                      filter_motion=cfg['filter_motion'])
        self.ticks = 0
        self._stamps = StampGate(1_000_000_000, 1_000_000_000 // cfg['pid_hz'])
        # Observations come on controller ticks (lockstep), or on the PID step that opens
        # a tick period (real time).
        self._observation_grid = self.tick_ns if self.lockstep else \
            1_000_000_000 // cfg['pid_hz']
        self._ids = IdGuard()
        self._own = None            # (stamp_ns, (4,) x, y, vx, vy)
        self._pending = None        # stamp_ns of the tick waiting for its observation
        self._states = None         # (stamp_ns, SwarmStateArrays)
        self._world = None          # (stamp_ns, WorldArrays)
        self._last_cmd = None       # (stamp_ns, TwistStamped)
        self._world_version = None  # of the world the last tick acted on
        state_qos = qos.state_qos(cfg['clock'])
        # raw: the odometry arrives serialized and is decoded with struct (ros/codec.py)
        self.create_subscription(Odometry, 'odom', self._on_odom, state_qos, raw=True)
        self.create_subscription(SwarmState, 'observed_states', self._on_states, state_qos)
        self.create_subscription(World, 'observed_world', self._on_world, state_qos)
        self.cmd_pub = self.create_publisher(TwistStamped, 'cmd_vel', qos.COMMAND)
        self.health = Health(self, watch_topic=self.resolve_topic_name('odom'), silence_s=0.75,
                             clock_mode=cfg['clock'])
        self._wait_timer = None   # realtime: one shot per tick, reset when a tick is pending
        if not self.lockstep and cfg['observation_wait_s'] > 0:
            self._wait_timer = self.create_timer(cfg['observation_wait_s'], self._on_wait_timer,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._wait_timer.cancel()
        self.ready = ReadyAnnouncer(self, 'controller', self.drone_id,
                                    reads=['odom', 'observed_states', 'observed_world'],
                                    writes=['cmd_vel'])

    def make_policy(self, cfg):
        """Return the policy object; implemented by the concrete controller nodes."""
        raise NotImplementedError

    @property
    def rejected(self):
        """Inputs rejected so far (odom, observed states and world)."""
        return self.health.rejected

    def _on_odom(self, msg):
        admitted = admit_odometry(msg, self._stamps, self.health)
        if admitted is None:
            return
        odom, order = admitted
        t = odom.stamp_ns
        if order == StampGate.NEW_EPISODE:
            # The simulator was reset: drop what is stamped after the new episode's time.
            self._pending = self._last_cmd = None
            self.pipeline.reset()
            if self._states is not None and self._states[0] > t:
                self._states = None
            if self._world is not None and self._world[0] > t:
                self._world = None
        self._own = (t, np.array([*odom.position[:2], *odom.velocity[:2]]))
        if t % self.tick_ns:
            return
        if self._last_cmd is not None and self._last_cmd[0] == t:
            self.cmd_pub.publish(self._last_cmd[1])  # the simulator re-sent this step
            return
        self._pending = t
        if self._wait_timer is not None:
            self._wait_timer.reset()
        self._try_act(timed_out=self._wait_timer is None)

    def _observation(self, msg, topic, read):
        """Return (stamp_ns, decoded) of an observed_* message, or None (rejected, counted)."""
        try:
            decoded = read(msg)
        except MessageError as error:
            return self.health.reject(topic, str(error))
        t = stamp_to_ns(msg.header.stamp)
        if t % self._observation_grid:
            return self.health.reject(topic, f'stamped {t * 1e-9:.4f} s, off the time grid of '
                                             'observations')
        return t, decoded

    def _on_states(self, msg):
        observed = self._observation(msg, 'observed_states', read_swarm_state)
        if observed is None:
            return
        t, states = observed
        if self._own is not None and t > self._own[0] + 1_000_000_000:
            return self.health.reject('observed_states', f'stamped {t * 1e-9:.3f} s, over a '
                                                         'second ahead of odom')
        try:
            self._ids.check(states.ids, new_episode=t == 0)
        except MessageError as error:
            return self.health.reject('observed_states', str(error))
        self._states = observed
        self._try_act()

    def _on_world(self, msg):
        observed = self._observation(msg, 'observed_world', read_world)
        if observed is not None:
            self._world = observed
            self._try_act()

    def _on_wait_timer(self):
        self._wait_timer.cancel()
        self._try_act(timed_out=True)

    def _try_act(self, timed_out=False):
        t = self._pending
        if t is None or self._states is None or self._world is None:
            return
        if self.lockstep:
            current = self._states[0] == t and self._world[0] == t
        else:   # the relay's first state of the tick period, maybe a PID period late
            current = self._states[0] >= t and self._world[0] >= t
        if not current and (self.lockstep or not timed_out):
            return
        self._pending = None
        if self._wait_timer is not None:
            self._wait_timer.cancel()
        states, world = self._states[1], self._world[1]
        if world.version != self._world_version:   # a command changed the goal or obstacles
            if self._world_version is not None:
                self.pipeline.new_world()
            self._world_version = world.version
        # Others whose rotors stopped (no FLAG_ALIVE) are not part of the swarm any more.
        alive = (states.flags & SwarmState.FLAG_ALIVE) > 0
        seen = Observation(states.position[alive], states.velocity[alive], world.goal,
                           world.obstacle_centres)
        velocity = self.pipeline.step(self._states[0] / 1e9, self._own[1], states.ids[alive],
                                      seen, world.obstacle_radii)
        msg = TwistStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
        msg.header.frame_id = 'world'
        msg.twist.linear.x, msg.twist.linear.y = float(velocity[0]), float(velocity[1])
        self.cmd_pub.publish(msg)
        self._last_cmd = (t, msg)
        self.ticks += 1

