"""Markers node: the swarm as ``visualization_msgs/MarkerArray``, for RViz and Foxglove.

Subscribes the truth (``/swarm/states``, ``/swarm/world``, the contacts of ``/swarm/events``)
and, for one chosen drone (``perceived_drone``), what that drone perceives after its noise relay
(``/drone<k>/observed_states``, ``/drone<k>/observed_world``). On every controller tick (state
stamps a multiple of ``1 / ctrl_hz``) it publishes ``/swarm/markers`` stamped with the tick's
sim time: the drones with their ids and velocity arrows, the goal with its tolerance circle,
the obstacles in their true shapes, fading trails, and the chosen drone's view of the others,
filtered as its controller filters them (``filter_sigma``: the same Kalman filter on the same
observations gives the same estimates), each with the margin its safety shield keeps (the
``safety_*`` parameters; see :mod:`swarm_sim.core.scene` for the namespaces).

The node only listens: the lockstep simulator does not wait for it.
"""

import numpy as np
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from swarm_msgs.msg import SwarmEvent, SwarmState, World
from swarm_sim.core.arrays import MessageError
from swarm_sim.core.perception import MOTIONS, ObservationFilter
from swarm_sim.core.safety import SafetyParams
from swarm_sim.core.scene import Perceived, SceneBuilder, shield_margins
from swarm_sim.core.spec import safety_from_parameters
from swarm_sim.ros import qos
from swarm_sim.ros.codec import (
    fill_marker_array,
    read_swarm_state,
    read_world,
    stamp_to_ns,
    stamp_to_seconds,
)
from swarm_sim.ros.health import Health
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.params import check_rates, CLOCK, CTRL_HZ, declare, Param, PID_HZ


#: How long a drone is drawn red after a contact event [s sim time].
CONTACT_SHOW_S = 0.5

CONTACTS = (SwarmEvent.COLLISION_DRONE_DRONE, SwarmEvent.COLLISION_DRONE_OBSTACLE,
            SwarmEvent.COLLISION_GROUND)


class MarkersNode(Node):
    """Publishes /swarm/markers: the swarm, its world and one drone's perception."""

    PARAMS = [
        CLOCK,
        PID_HZ,
        CTRL_HZ,
        Param('perceived_drone', 0, 'drone whose perception (after its relay and filter) is '
                                    'drawn; -1: none', -1, 10_000),
        Param('filter_sigma', 0.0, "that drone's controller filter sigma (as its controller's "
                                   'filter_sigma) [m, m/s]; 0: no filter', 0.0, 100.0),
        Param('filter_motion', 'cv', "that drone's controller filter motion model (as its "
                                     "controller's filter_motion)", choices=MOTIONS),
        Param('safety_distance', SafetyParams.distance,
              "shield margin drawn around the perceived drones' centres [m] (as the "
              "controllers' safety_distance)", 0.0, 10.0),
        Param('safety_sigmas', SafetyParams.sigmas,
              'standard deviations of the estimates added to the drawn margins', 0.0, 10.0),
        Param('safety_obstacle_distance', SafetyParams.obstacle_distance,
              'margin drawn outside the perceived obstacle surfaces [m]', 0.0, 10.0),
        Param('safety_epsilon', SafetyParams.epsilon,
              "shield chance constraint (as the controllers' safety_epsilon); 0: the sigma "
              'margins', 0.0, 0.5),
        Param('safety_handover_radius', SafetyParams.handover_radius,
              'shield hand-over radius around the perceived goal [m]', 0.0, 100.0),
        Param('safety_handover_sigmas', SafetyParams.handover_sigmas,
              'standard deviations within the hand-over radius', 0.0, 10.0),
        Param('trail_s', 4.0, 'length of the trails [s sim time]', 0.0, 600.0),
    ]

    def __init__(self, **kwargs):
        super().__init__('markers', **kwargs)
        cfg = declare(self, self.PARAMS)
        check_rates(cfg['pid_hz'], cfg['ctrl_hz'])
        self.cfg = cfg
        self.tick_ns = 1_000_000_000 // cfg['ctrl_hz']
        self.safety = safety_from_parameters(cfg, horizon_s=1.0 / cfg['ctrl_hz'])
        self.filter = ObservationFilter(cfg['filter_sigma'], motion=cfg['filter_motion'])
        self.scene = None            # SceneBuilder, once the world is known
        self.published = 0
        self._contacts = {}          # drone id -> sim time of its last contact [s]
        self._perceived = None       # Perceived of the chosen drone's newest observation
        self._observed_world = None  # (stamp_ns, WorldArrays)
        self.pub = self.create_publisher(MarkerArray, '/swarm/markers', qos.EVENTS)
        state_qos = qos.recording_qos(cfg['clock'])
        self.create_subscription(World, '/swarm/world', self._on_world, qos.LATCHED_READER)
        self.create_subscription(SwarmState, '/swarm/states', self._on_states, state_qos,
                                 raw=True)   # decoded with NumPy (ros/codec.py)
        self.create_subscription(SwarmEvent, '/swarm/events', self._on_event, qos.EVENTS)
        k = cfg['perceived_drone']
        if k >= 0:
            observed_qos = qos.state_qos(cfg['clock'])
            self.create_subscription(SwarmState, f'/drone{k}/observed_states',
                                     self._on_observed_states, observed_qos)
            self.create_subscription(World, f'/drone{k}/observed_world',
                                     self._on_observed_world, observed_qos)
        self._own = None             # (3,) the chosen drone's true position
        self.health = Health(self, watch_topic='/swarm/states', silence_s=0.75,
                             clock_mode=cfg['clock'])

    def _on_world(self, msg):
        try:
            world = read_world(msg)
        except MessageError as error:
            return self.health.reject('/swarm/world', str(error))
        self.scene = SceneBuilder(world, self.cfg['trail_s'])

    def _on_event(self, msg):
        if msg.kind == SwarmEvent.EPISODE_START:
            self._contacts.clear()
            self.filter.reset()
            self._perceived = self._observed_world = None
            if self.scene is not None:
                self.scene.reset()
        elif msg.kind in CONTACTS:
            t = stamp_to_seconds(msg.header.stamp)
            self._contacts[msg.drone_id] = t
            if msg.kind == SwarmEvent.COLLISION_DRONE_DRONE:
                self._contacts[msg.other_id] = t

    def _on_observed_world(self, msg):
        try:
            self._observed_world = (stamp_to_ns(msg.header.stamp), read_world(msg))
        except MessageError as error:
            self.health.reject('observed_world', str(error))

    def _on_observed_states(self, msg):
        try:
            seen = read_swarm_state(msg)
        except MessageError as error:
            return self.health.reject('observed_states', str(error))
        if self._observed_world is None or self._own is None:
            return
        world = self._observed_world[1]
        alive = (seen.flags & SwarmState.FLAG_ALIVE) > 0
        ids = seen.ids[alive]
        position, _, goal, obstacles = self.filter(
            seen.time, ids, seen.position[alive], seen.velocity[alive], world.goal,
            world.obstacle_centres)
        margins = shield_margins(self.safety, self._own, goal, self.filter.position_std(),
                                 world.obstacle_radii, self.filter.velocity_std())
        self._perceived = Perceived(self.cfg['perceived_drone'], ids, position, margins[0],
                                    obstacles, margins[1])

    def _on_states(self, data):
        if self.scene is None:
            return
        try:
            state = read_swarm_state(data)
        except MessageError as error:
            return self.health.reject('/swarm/states', str(error))
        self.health.fed()
        k = self.cfg['perceived_drone']
        row = np.flatnonzero(state.ids == k)
        if row.size:
            self._own = state.position[row[0]]
        stamp_ns = round(state.time * 1e9)
        if stamp_ns % self.tick_ns:
            return   # the trails and markers move on controller ticks
        contact = [i for i, t in self._contacts.items() if state.time - t <= CONTACT_SHOW_S]
        shapes = self.scene.build(state.time, state.ids, state.position, state.velocity,
                                  contact, self._perceived)
        self.pub.publish(fill_marker_array(shapes, stamp_ns))
        self.published += 1


def main(args=None):
    """Entry point of ``ros2 run swarm_sim markers_node``."""
    return run_node(MarkersNode, args, prog='swarm_sim markers_node')


if __name__ == '__main__':
    raise SystemExit(main())
