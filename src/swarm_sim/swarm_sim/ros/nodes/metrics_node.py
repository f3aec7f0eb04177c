"""Metrics node: the thesis's reward (Eq. 4.1 / 4.2) and collision counts, live on a topic.

Subscribes ``/swarm/states``, ``/swarm/world`` and ``/swarm/events``; publishes
``/swarm/metrics`` (``swarm_msgs/SwarmMetrics``) at every reward tick (``reward_hz`` of
config/reward.yaml, 5 Hz), closest approaches taken over every state, collisions from the
simulator's contact events.
A new episode (``EPISODE_START``) starts the sums again.
"""

import numpy as np
from rclpy.node import Node

from swarm_msgs.msg import SwarmEvent, SwarmMetrics, SwarmState, World
from swarm_sim.core.arrays import check_ids, MessageError
from swarm_sim.core.resources import reward_config_path
from swarm_sim.core.reward import EpisodeMetrics, RewardParams
from swarm_sim.ros import qos
from swarm_sim.ros.codec import (
    cdr_stamp,
    read_swarm_state,
    read_world,
    stamp_to_seconds,
    to_float64_array,
    to_int32_array,
)
from swarm_sim.ros.health import Health
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.params import CLOCK, ConfigError, declare, Param, PID_HZ


COLLISIONS = (SwarmEvent.COLLISION_DRONE_DRONE, SwarmEvent.COLLISION_DRONE_OBSTACLE,
              SwarmEvent.COLLISION_GROUND)


class MetricsNode(Node):
    """Scores the swarm with the thesis's reward and publishes /swarm/metrics."""

    PARAMS = [
        Param('reward_config', '', 'reward constants YAML; empty: the installed reward.yaml'),
        CLOCK,
        PID_HZ,
    ]

    def __init__(self, **kwargs):
        super().__init__('metrics', **kwargs)
        cfg = declare(self, self.PARAMS)
        try:
            self.reward = RewardParams.from_yaml(cfg['reward_config'] or reward_config_path())
        except (OSError, ValueError) as error:
            raise ConfigError(f'reward constants: {error}') from None
        self.score_every = max(1, round(cfg['pid_hz'] / self.reward.reward_hz))
        self.metrics = None
        self._world = None
        self.pub = self.create_publisher(SwarmMetrics, '/swarm/metrics', qos.EVENTS)
        state_qos = qos.recording_qos(cfg['clock'])
        self.create_subscription(World, '/swarm/world', self._on_world,
                                 qos.LATCHED_READER)
        self.create_subscription(SwarmState, '/swarm/states', self._on_states, state_qos,
                                 raw=True)   # decoded with NumPy (ros/codec.py)
        self.create_subscription(SwarmEvent, '/swarm/events', self._on_event, qos.EVENTS)
        self._last_step = -1
        self.health = Health(self, watch_topic='/swarm/states', silence_s=0.75,
                             clock_mode=cfg['clock'])

    def _on_world(self, msg):
        try:
            self._world = read_world(msg)
        except MessageError as error:
            return self.health.reject('/swarm/world', str(error))
        self.metrics = None

    def _on_event(self, msg):
        if msg.kind == SwarmEvent.EPISODE_START:
            self.metrics, self._last_step = None, -1
        elif msg.kind in COLLISIONS and self.metrics is not None:
            other = msg.other_id if msg.kind == SwarmEvent.COLLISION_DRONE_DRONE else None
            if not self.metrics.add_collision(stamp_to_seconds(msg.header.stamp), msg.drone_id,
                                              other):
                self.health.reject('/swarm/events', f'collision of unknown drones '
                                                    f'{msg.drone_id}, {msg.other_id}')

    def _on_states(self, data):
        if self._world is None:
            return
        try:
            state = read_swarm_state(data)
            if state.step <= self._last_step:
                self.health.fed()   # a re-sent state: the simulator lives, waiting
                return
            check_ids(state, state.ids.size if self.metrics is None else len(self.metrics.ids))
        except MessageError as error:
            return self.health.reject('/swarm/states', str(error))
        self.health.fed()
        world = self._world
        if self.metrics is None:
            self.metrics = EpisodeMetrics(self.reward, state.ids, world.goal,
                                          world.goal_tolerance, world.obstacle_centres,
                                          world.obstacle_radii)
        self._last_step = state.step
        scored = state.step % self.score_every == 0
        self.metrics.add_state(state.time, state.position, score=scored)
        if not scored:
            return   # published once per reward tick
        m = self.metrics
        cumulative = np.array([m.drones[int(i)].reward for i in state.ids])
        out = SwarmMetrics(step=state.step, episode_reward=m.episode_reward,
                           drones_at_goal=m.drones_at_goal(), collisions=m.collisions,
                           min_pair_distance=m.min_pair_distance,
                           min_obstacle_clearance=m.min_obstacle_clearance)
        out.header.stamp.sec, out.header.stamp.nanosec = cdr_stamp(data)
        out.ids = to_int32_array(state.ids)
        out.reward = to_float64_array(m.last_reward)
        out.cumulative_reward = to_float64_array(cumulative)
        out.goal_distance = to_float64_array(m.goal_distance)
        self.pub.publish(out)


def main(args=None):
    """Entry point of ``ros2 run swarm_sim metrics_node``."""
    return run_node(MetricsNode, args, prog='swarm_sim metrics_node')


if __name__ == '__main__':
    raise SystemExit(main())
