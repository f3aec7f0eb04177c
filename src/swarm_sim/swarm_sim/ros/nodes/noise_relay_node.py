"""Noise relay node: the channel between the truth and what one drone perceives.

Republishes ``/swarm/states`` and ``/swarm/world`` as the drone's ``observed_states`` and
``observed_world`` through a :class:`swarm_sim.core.noise.NoiseChannel` of its own (independent
noise per receiving drone, seeded by ``seed`` and the drone id). It publishes on controller ticks
only (``publish_hz``, default the controller's 5 Hz): nothing else reads these topics, and one
noise draw per decision is the thesis's model. In real time it publishes the first state of each
tick period, so a lost tick state (best effort) delays the view by one PID period. The noise
parameters change at run time::

    ros2 param set /drone1/noise_relay position_sigma 0.5      # ros2cli or the stand-in
    ros2 run swarm_sim inject --drone 1 --position-sigma 0.5   # the project's own client

With every sigma, the dropout and the delay at zero it is an exact pass-through.

The world changes when the swarm is commanded (``swarm_sim.ros.commands``): each state names the
``/swarm/world`` version it was simulated in, and the relay observes it with that version,
holding the state until that world arrived, so that the view does not depend on which topic
DDS delivered first.
"""

from dataclasses import replace

from rclpy.node import Node

from swarm_msgs.msg import SwarmState, World
from swarm_sim.core.arrays import MessageError
from swarm_sim.core.guards import IdGuard, StampGate
from swarm_sim.core.noise import MODELS, NoiseChannel, NoiseParams
from swarm_sim.ros import qos
from swarm_sim.ros.codec import (
    cdr_stamp_ns,
    fill_swarm_state,
    fill_world,
    read_swarm_state,
    read_world,
)
from swarm_sim.ros.health import Health
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.params import (
    check_rates,
    CLOCK,
    ConfigError,
    declare,
    DRONE_ID,
    drone_id_from,
    Param,
    PID_HZ,
    validating_callback,
)
from swarm_sim.ros.ready import ReadyAnnouncer


NOISE_PARAMS = [
    Param('position_sigma', 0.0, "noise on the other drones' positions [m]", 0.0, 100.0,
          read_only=False),
    Param('velocity_sigma', 0.0, "noise on the other drones' velocities [m/s]", 0.0, 100.0,
          read_only=False),
    Param('goal_sigma', 0.0, 'noise on the goal position [m]', 0.0, 100.0, read_only=False),
    Param('obstacle_sigma', 0.0, 'noise on the obstacle centres [m]', 0.0, 100.0,
          read_only=False),
    Param('model', 'gaussian',
          "'gaussian': x + N(0, sigma^2); 'uniform': x * (1 + U(-sigma, sigma)) (thesis code)",
          choices=MODELS, read_only=False),
    Param('dropout', 0.0, "probability that a drone's observation is not refreshed", 0.0, 1.0,
          read_only=False),
    Param('delay_steps', 0, 'publications between observation and delivery', 0, 1000,
          read_only=False),
]


class NoiseRelayNode(Node):
    """Republishes the true swarm state and world as one drone's noisy, delayed, lossy view."""

    PARAMS = [
        DRONE_ID,
        Param('seed', 0, 'seed of the noise (combined with the drone id)', 0, 2**31 - 1),
        CLOCK,
        PID_HZ,
        Param('publish_hz', 5, 'publication rate [Hz] (the controller rate); divides pid_hz', 1,
              1_000),
        *NOISE_PARAMS,
    ]

    def __init__(self, **kwargs):
        super().__init__('noise_relay', **kwargs)
        cfg = declare(self, self.PARAMS)
        check_rates(cfg['pid_hz'], cfg['publish_hz'])
        self.drone_id = drone_id_from(self, cfg['drone_id'])
        try:
            params = NoiseParams(**{p.name: cfg[p.name] for p in NOISE_PARAMS})
        except ValueError as error:
            raise ConfigError(str(error)) from None
        self.channel = NoiseChannel(params, cfg['seed'], self.drone_id)
        self.tick_ns = 1_000_000_000 // cfg['publish_hz']
        self._worlds = {}   # version -> WorldArrays (the newest few)
        self._held = None   # raw state waiting for its world version
        self._last = None   # (step, states msg, world msg) of the latest publication
        self._stamps = StampGate(1_000_000_000, 1_000_000_000 // cfg['pid_hz'])
        self.lockstep = cfg['clock'] == 'lockstep'
        self._published_ns = None   # stamp of the latest publication
        self._ids = IdGuard()
        state_qos = qos.state_qos(cfg['clock'])
        self.states_pub = self.create_publisher(SwarmState, 'observed_states', state_qos)
        self.world_pub = self.create_publisher(World, 'observed_world', state_qos)
        self.create_subscription(World, '/swarm/world', self._on_world,
                                 qos.LATCHED_READER)
        # raw: every PID step's state arrives, only a tick's is decoded (ros/codec.py)
        self.create_subscription(SwarmState, '/swarm/states', self._on_states, state_qos,
                                 raw=True)
        self.health = Health(self, watch_topic='/swarm/states', silence_s=0.75,
                             clock_mode=cfg['clock'])
        self.add_on_set_parameters_callback(
            validating_callback(NOISE_PARAMS, self._apply_noise_changes))
        self.ready = ReadyAnnouncer(self, 'relay', self.drone_id,
                                    reads=['/swarm/states', '/swarm/world'],
                                    writes=['observed_states', 'observed_world'])

    def _apply_noise_changes(self, changes):
        self.channel.update(**changes)
        self.get_logger().info(f'noise changed: {changes}')

    def _on_world(self, msg):
        try:
            world = read_world(msg)
        except MessageError as error:
            return self.health.reject('/swarm/world', str(error))
        if world.version == 0:
            self._worlds.clear()   # a new episode's world
        self._worlds[world.version] = world
        for old in sorted(self._worlds)[:-8]:
            del self._worlds[old]
        if self._held is not None:
            held, self._held = self._held, None
            self._on_states(held)

    def _world_for(self, version):
        """Return the world of ``version``: the newest held at or below it (or the oldest)."""
        known = [v for v in self._worlds if v <= version]
        return self._worlds[max(known) if known else min(self._worlds)]

    @property
    def rejected(self):
        """Inputs rejected so far (swarm states and world)."""
        return self.health.rejected

    def _on_states(self, data):
        try:
            t = cdr_stamp_ns(data)
        except MessageError as error:
            return self.health.reject('/swarm/states', str(error))
        # Lockstep: the tick's own state. Real time: the first state of each tick period, so
        # a lost tick state (best effort) costs one PID period, not a controller period; and
        # that state again when the simulator re-sends it (step 0, until every drone answered).
        skip = t % self.tick_ns if self.lockstep else self._published_ns is not None and \
            t != self._published_ns and t // self.tick_ns == self._published_ns // self.tick_ns
        if not self._worlds or skip:
            self.health.fed()
            return
        try:
            truth = read_swarm_state(data)
        except MessageError as error:
            return self.health.reject('/swarm/states', str(error))
        if truth.world_version > max(self._worlds):
            self._held = data   # its world is on the way
            return
        order = self._stamps.check(t)
        if order in StampGate.REJECTED:
            return self.health.reject('/swarm/states', f'stamp {t * 1e-9:.3f} s is {order}')
        try:
            self._ids.check(truth.ids, new_episode=order == StampGate.NEW_EPISODE)
        except MessageError as error:
            return self.health.reject('/swarm/states', str(error))
        self.health.fed()
        if order == StampGate.NEW_EPISODE:
            self.channel.reset()   # the simulator was reset: a new episode, the same noise seed
            self._last = None
        if order == StampGate.DUPLICATE and self._last is not None and \
                self._last[0] == truth.step:
            self.world_pub.publish(self._last[2])   # the simulator re-sent this step
            self.states_pub.publish(self._last[1])
            return
        world = self._world_for(truth.world_version)
        obs = self.channel.observe(truth.ids, truth.position, truth.velocity, world.goal,
                                   world.obstacle_centres)
        observed_world = fill_world(World(), truth.time, replace(
            world, goal=obs.goal, obstacle_centres=obs.obstacle_centres))
        observed = fill_swarm_state(SwarmState(), truth.step, truth.time, truth.ids,
                                    obs.position, obs.velocity, truth.flags)
        for stamped in (observed, observed_world):   # the truth's stamp, exactly
            stamped.header.stamp.sec, stamped.header.stamp.nanosec = divmod(t, 1_000_000_000)
        self.world_pub.publish(observed_world)
        self.states_pub.publish(observed)
        self._last = (truth.step, observed, observed_world)
        self._published_ns = t


def main(args=None):
    """Entry point of ``ros2 run swarm_sim noise_relay``."""
    return run_node(NoiseRelayNode, args, prog='swarm_sim noise_relay')


if __name__ == '__main__':
    raise SystemExit(main())
