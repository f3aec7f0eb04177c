"""What a viewer draws of the swarm, as plain shapes (no ROS).

:class:`SceneBuilder` turns one state of the swarm (and, for one chosen drone, what that drone
perceives) into a list of :class:`Shape`: the vocabulary of ``visualization_msgs/Marker``
(spheres, cylinders, arrows, line strips, sphere lists, text), in the world frame (ENU, metres).
``swarm_sim.ros.nodes.markers_node`` publishes them as a ``MarkerArray``; nothing here knows
about messages. Every shape has a stable ``(namespace, id)``, so a viewer updates it in place:

- ``drones``: one sphere per drone (red while in contact), ``labels`` its id above it,
  ``velocity`` an arrow of its velocity;
- ``goal``: the goal, ``goal_tolerance`` the tolerance circle around it;
- ``obstacles``: each obstacle in its true shape (sphere, or vertical cylinder);
- ``trails``: per drone a line strip of its last ``trail_s`` seconds, fading towards the past;
- ``perceived``: the others as the chosen drone perceives them (after the noise relay and its
  filter), ``perceived_margin`` the shield's margin around each (circles), and
  ``perceived_obstacles`` the obstacles as that drone perceives them, with their margin.
"""

from collections import deque
from dataclasses import dataclass, field

import numpy as np


SPHERE, CYLINDER, ARROW, LINE_STRIP, LINE_LIST, SPHERE_LIST, TEXT = (
    'sphere', 'cylinder', 'arrow', 'line_strip', 'line_list', 'sphere_list', 'text')

DRONE_RADIUS = 0.06       # [m] drawn size of a Crazyflie (its arm span is about 0.13 m)
CIRCLE_SEGMENTS = 32      # of the goal's circle
MARGIN_SEGMENTS = 16      # of each margin circle (one per perceived drone: keep them cheap)


@dataclass
class Shape:
    """One drawable: a ``visualization_msgs/Marker`` without the message.

    ``position`` is the shape's centre (an arrow's and a list's is the origin: their geometry is
    in ``points``); ``scale`` follows the Marker conventions (a sphere's diameters, an arrow's
    shaft and head diameters, a line's width); ``color`` RGBA in 0..1; ``points`` (K, 3) and
    ``colors`` (K, 4) per vertex where the type has vertices.
    """

    namespace: str
    id: int
    kind: str
    position: tuple = (0.0, 0.0, 0.0)
    scale: tuple = (1.0, 1.0, 1.0)
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    points: np.ndarray | None = None
    colors: np.ndarray | None = None
    text: str = ''


@dataclass
class Perceived:
    """What one drone perceives: filtered estimates and the shield's margins around them.

    ``ids`` (K,) and ``position`` (K, 3) the other drones; ``margin`` (K,) the shield's margin
    around each [m]; ``obstacle_centres`` (M, 3), ``obstacle_margin`` (M,) the obstacles' and
    the margin kept from their centres [m] (radius + margin).
    """

    drone_id: int
    ids: np.ndarray
    position: np.ndarray
    margin: np.ndarray
    obstacle_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    obstacle_margin: np.ndarray = field(default_factory=lambda: np.zeros(0))


def drone_colors(n):
    """Return (n, 4) distinct RGBA colours, one per drone (matplotlib's tab10 cycle)."""
    tab10 = np.array([
        (0.12, 0.47, 0.71), (1.00, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
        (0.58, 0.40, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.50, 0.50, 0.50),
        (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)])
    rgb = tab10[np.arange(n) % len(tab10)]
    return np.hstack([rgb, np.ones((n, 1))])


def circle(centre, radius, segments=CIRCLE_SEGMENTS):
    """Return the (segments + 1, 3) closed polyline of a horizontal circle."""
    a = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    c = np.asarray(centre, dtype=float)
    return np.column_stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a),
                            np.full(segments + 1, c[2])])


def circles_as_segments(centres, radii, segments=CIRCLE_SEGMENTS):
    """Return the (2 * K * segments, 3) point pairs (a LINE_LIST) of K horizontal circles."""
    pairs = []
    for centre, radius in zip(np.reshape(centres, (-1, 3)), np.ravel(radii), strict=True):
        ring = circle(centre, radius, segments)
        pairs.append(np.stack([ring[:-1], ring[1:]], axis=1).reshape(-1, 3))
    return np.concatenate(pairs) if pairs else np.zeros((0, 3))


class SceneBuilder:
    """Builds the scene of each frame; keeps the trails between frames.

    Args:
        world: the :class:`swarm_sim.core.arrays.WorldArrays` of the episode (true).
        trail_s: length of the trails [s sim time].

    """

    def __init__(self, world, trail_s=4.0):
        self.world = world
        self.trail_s = float(trail_s)
        self._trails = {}   # id -> deque of (t, (3,) position)

    def reset(self):
        """Forget the trails (a new episode)."""
        self._trails.clear()

    def trail(self, drone_id):
        """Return the (K, 3) positions of ``drone_id``'s trail, oldest first."""
        points = self._trails.get(int(drone_id), ())
        return np.array([p for _, p in points]).reshape(-1, 3)

    def build(self, t, ids, position, velocity, in_contact=(), perceived=None):
        """Return the shapes of one frame.

        ``t`` sim time [s]; ``ids`` (N,), ``position`` and ``velocity`` (N, 3) the true swarm;
        ``in_contact`` ids of drones touching something now (drawn red); ``perceived`` a
        :class:`Perceived`, or None.
        """
        ids = np.asarray(ids, dtype=int)
        position = np.asarray(position, dtype=float).reshape(-1, 3)
        velocity = np.asarray(velocity, dtype=float).reshape(-1, 3)
        self._add_to_trails(t, ids, position)
        colors = drone_colors(int(ids.max()) + 1 if len(ids) else 0)
        contact = set(int(i) for i in in_contact)
        shapes = []
        for i, p, v in zip(ids, position, velocity, strict=True):
            color = (0.9, 0.0, 0.0, 1.0) if int(i) in contact else tuple(colors[i])
            d = 2 * DRONE_RADIUS
            shapes.append(Shape('drones', int(i), SPHERE, tuple(p), (d, d, d * 0.5), color))
            shapes.append(Shape('labels', int(i), TEXT, (p[0], p[1], p[2] + 0.15),
                                (0.0, 0.0, 0.12), (1.0, 1.0, 1.0, 1.0), text=str(int(i))))
            shapes.append(Shape('velocity', int(i), ARROW, scale=(0.03, 0.06, 0.08),
                                color=color, points=np.array([p, p + v])))
            shapes.append(self._trail_shape(int(i), colors[i]))
        shapes += self._world_shapes()
        if perceived is not None:
            shapes += self._perceived_shapes(perceived, colors)
        return shapes

    def _add_to_trails(self, t, ids, position):
        for i, p in zip(ids, position, strict=True):
            points = self._trails.setdefault(int(i), deque())
            if points and t < points[-1][0]:   # time went back: a new episode
                points.clear()
            points.append((float(t), p.copy()))
            while points and t - points[0][0] > self.trail_s:
                points.popleft()

    def _trail_shape(self, drone_id, color):
        points = self._trails[drone_id]
        xyz = np.array([p for _, p in points]).reshape(-1, 3)
        age = np.array([points[-1][0] - s for s, _ in points])
        colors = np.tile(np.asarray(color, dtype=float), (len(xyz), 1))
        colors[:, 3] = 1.0 - 0.9 * age / max(self.trail_s, 1e-9)  # fades towards the past
        return Shape('trails', drone_id, LINE_STRIP, scale=(0.02, 0.0, 0.0),
                     color=tuple(color), points=xyz, colors=colors)

    def _world_shapes(self):
        world = self.world
        goal = tuple(world.goal)
        shapes = [Shape('goal', 0, SPHERE, goal, (0.1, 0.1, 0.1), (0.1, 0.8, 0.1, 1.0)),
                  Shape('goal_tolerance', 0, LINE_STRIP, scale=(0.02, 0.0, 0.0),
                        color=(0.1, 0.8, 0.1, 0.8),
                        points=circle(world.goal, world.goal_tolerance))]
        for k, (centre, radius, height, shape) in enumerate(zip(
                world.obstacle_centres, world.obstacle_radii, world.obstacle_heights,
                world.obstacle_shapes, strict=True)):
            d = 2.0 * float(radius)
            if int(shape) == 0:   # sphere (swarm_msgs/World.SHAPE_SPHERE)
                shapes.append(Shape('obstacles', k, SPHERE, tuple(centre), (d, d, d),
                                    (0.9, 0.45, 0.1, 0.9)))
            else:
                shapes.append(Shape('obstacles', k, CYLINDER, tuple(centre),
                                    (d, d, float(height)), (0.9, 0.45, 0.1, 0.9)))
        return shapes

    def _perceived_shapes(self, perceived, colors):
        others = np.asarray(perceived.ids) != perceived.drone_id
        position = np.asarray(perceived.position, dtype=float).reshape(-1, 3)[others]
        margin = np.asarray(perceived.margin, dtype=float)[others]
        color = tuple(colors[perceived.drone_id][:3]) if perceived.drone_id < len(colors) \
            else (1.0, 1.0, 1.0)
        d = 1.5 * DRONE_RADIUS
        return [
            Shape('perceived', 0, SPHERE_LIST, scale=(d, d, d), color=(*color, 0.6),
                  points=position),
            Shape('perceived_margin', 0, LINE_LIST, scale=(0.01, 0.0, 0.0),
                  color=(*color, 0.8),
                  points=circles_as_segments(position, margin, MARGIN_SEGMENTS)),
            Shape('perceived_obstacles', 0, LINE_LIST, scale=(0.01, 0.0, 0.0),
                  color=(*color, 0.8),
                  points=circles_as_segments(perceived.obstacle_centres,
                                             perceived.obstacle_margin, CIRCLE_SEGMENTS)),
        ]


def shield_margins(safety, own, goal, position_std, obstacle_radii, velocity_std=None):
    """Return the shield's margins ``(drones (K,), obstacles (M,))`` of one drone's view [m].

    As :func:`swarm_sim.core.safety.shield` keeps them
    (:meth:`~swarm_sim.core.safety.SafetyParams.drone_margins` from each other drone's estimated
    centre, ``radius + obstacle_distance + sigmas * std`` from each obstacle's). ``safety`` a
    :class:`~swarm_sim.core.safety.SafetyParams`; ``own`` (2+,) the drone's position; ``goal``
    its estimated goal; ``position_std`` the filter's ``(others (K,), obstacles (M,))`` and
    ``velocity_std`` its (K,) velocity stds (None: zero).
    """
    others_std, obstacle_std = position_std
    goal_distance = float(np.linalg.norm(np.asarray(goal, dtype=float)[:2]
                                         - np.asarray(own, dtype=float)[:2]))
    drones = safety.drone_margins(others_std, velocity_std, goal_distance)
    obstacles = safety.obstacle_margins(obstacle_radii, obstacle_std)
    return drones, obstacles
