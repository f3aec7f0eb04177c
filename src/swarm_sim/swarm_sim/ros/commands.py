"""The simulator's run-time commands: services, the goal topic and the ``/swarm/fly_to`` action.

:class:`CommandServer` gives the simulator node the interfaces of crazyswarm2 and Nav2 a ROS user
expects, over one :class:`swarm_sim.core.command.Commander`:

- services ``/all/takeoff``, ``/all/land``, ``/all/go_to`` and, per drone,
  ``/drone<i>/takeoff`` and ``/drone<i>/land`` (``swarm_msgs/srv/Takeoff``, ``Land``, ``GoTo``);
- ``/swarm/add_obstacle`` and ``/swarm/remove_obstacle``;
- the topics ``/swarm/goal`` and ``/clicked_point`` (``geometry_msgs/PointStamped``, frame
  ``world``: the publish-point tool of Foxglove and RViz);
- the action ``/swarm/fly_to`` (``swarm_msgs/action/FlyTo``): feedback once per second of sim
  time, the result when every drone is within the tolerance, on the timeout or on a contact;
  canceling makes the swarm hover where it is.

Every request is checked at once against a copy of the commander (a service answers
``success: false`` with the reason, a goal is rejected and the reason logged and published as a
``COMMAND_REJECTED`` event); an accepted one is queued and applied by the simulator at its next
step, before that step's state is published, so that every node sees the new world (and the
state naming its version) at the same sim time. The swarm keeps flying its last command
whatever is rejected.
"""

import copy
import json
import math

from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

from swarm_msgs.action import FlyTo
from swarm_msgs.msg import SwarmEvent
from swarm_msgs.srv import AddObstacle, GoTo, Land, RemoveObstacle, Takeoff
from swarm_sim.core.command import CommandError, next_tick


_SHAPES = {AddObstacle.Request.SHAPE_SPHERE: 'sphere',
           AddObstacle.Request.SHAPE_CYLINDER: 'cylinder'}
DEFAULT_TAKEOFF_S, DEFAULT_LAND_S, DEFAULT_FLY_TO_TIMEOUT_S = 2.0, 3.0, 60.0


class CommandServer:
    """The command interfaces of the simulator node ``node`` (a :class:`SimNode`).

    The node calls :meth:`apply` at each step, before publishing the state, and
    :meth:`after_state` after it.
    """

    def __init__(self, node, per_drone=True):
        self.node = node
        self._queue = []      # (description, fn(commander, t_s, position)) to apply
        self._flight = None   # the fly_to goal in flight: dict
        n = node.n
        node.create_service(Takeoff, '/all/takeoff', lambda q, r: self._takeoff(None, q, r))
        node.create_service(Land, '/all/land', lambda q, r: self._land(None, q, r))
        node.create_service(GoTo, '/all/go_to', self._go_to)
        node.create_service(AddObstacle, '/swarm/add_obstacle', self._add_obstacle)
        node.create_service(RemoveObstacle, '/swarm/remove_obstacle', self._remove_obstacle)
        if per_drone:
            for i in range(n):
                node.create_service(Takeoff, f'/drone{i}/takeoff',
                                    lambda q, r, i=i: self._takeoff([i], q, r))
                node.create_service(Land, f'/drone{i}/land',
                                    lambda q, r, i=i: self._land([i], q, r))
        for topic in ('/swarm/goal', '/clicked_point'):
            node.create_subscription(PointStamped, topic,
                                     lambda msg, topic=topic: self._on_goal(topic, msg), 10)
        self._action = ActionServer(
            node, FlyTo, '/swarm/fly_to', execute_callback=self._execute,
            goal_callback=self._on_fly_to_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

    # -- requests -------------------------------------------------------------------------------

    def _submit(self, description, fn):
        """Check ``fn`` on a copy of the commander now; queue it. Returns the error or None."""
        node = self.node
        trial = copy.deepcopy(node.commander)
        try:
            fn(trial, node.now_s, node.physics.state().position)
        except CommandError as error:
            node.get_logger().warning(f'{description} rejected: {error}')
            node.event(SwarmEvent.COMMAND_REJECTED, detail=f'{description}: {error}')
            return str(error)
        self._queue.append((description, fn))
        return None

    def _answer(self, response, description, fn):
        error = self._submit(description, fn)
        response.success = error is None
        response.message = error or f'{description}: from step {self.node.step + 1}'
        return response

    def _takeoff(self, drones, request, response):
        height = request.height or self.node.scenario.altitude
        duration = request.duration or DEFAULT_TAKEOFF_S
        who = 'all' if drones is None else f'drone {drones[0]}'
        return self._answer(response, f'takeoff {who} to {height:g} m in {duration:g} s',
                            lambda c, t, _: c.takeoff(drones, height, duration,
                                                      next_tick(t, c.scenario.ctrl_hz)))

    def _land(self, drones, request, response):
        duration = request.duration or DEFAULT_LAND_S
        who = 'all' if drones is None else f'drone {drones[0]}'
        return self._answer(response, f'land {who} in {duration:g} s',
                            lambda c, t, _: c.land(drones, duration,
                                                   next_tick(t, c.scenario.ctrl_hz)))

    def _go_to(self, request, response):
        goal, tol = (request.goal.x, request.goal.y), request.tolerance or None
        self._answer(response, f'go_to [{goal[0]:g}, {goal[1]:g}]',
                     lambda c, *_: c.go_to(goal, tol))
        if response.success:
            self._preempt('a go_to request')
        return response

    def _add_obstacle(self, request, response):
        shape = _SHAPES.get(request.shape)
        centre = [request.centre.x, request.centre.y] + (
            [request.centre.z] if request.centre.z else [])
        description = f'add_obstacle {shape or request.shape} at [{centre[0]:g}, {centre[1]:g}]'
        if shape is None:
            response.success, response.index = False, -1
            response.message = f'{description}: shape must be 0 (sphere) or 1 (cylinder)'
            return response
        self._answer(response, description, lambda c, _, position: c.add_obstacle(
            shape, centre, request.radius, request.height, position))
        response.index = len(self.node.commander.obstacles) + sum(
            d.startswith('add_obstacle') for d, _ in self._queue) - 1 if response.success else -1
        return response

    def _remove_obstacle(self, request, response):
        index = request.index
        return self._answer(response, f'remove_obstacle {index}',
                            lambda c, *_: c.remove_obstacle(index))

    def _on_goal(self, topic, msg):
        frame = msg.header.frame_id
        goal = (msg.point.x, msg.point.y)
        if frame not in ('world', ''):
            detail = f'{topic} goal in frame {frame!r}: goals are in frame world'
            self.node.get_logger().warning(f'rejected: {detail}')
            self.node.event(SwarmEvent.COMMAND_REJECTED, detail=detail)
            return
        if self._submit(f'{topic} [{goal[0]:g}, {goal[1]:g}]',
                        lambda c, *_: c.go_to(goal)) is None:
            self._preempt(topic)

    # -- the fly_to action ----------------------------------------------------------------------

    def _on_fly_to_goal(self, request):
        goal, tol = (request.goal.x, request.goal.y), request.tolerance or None
        timeout = request.timeout or DEFAULT_FLY_TO_TIMEOUT_S
        if not (math.isfinite(timeout) and timeout > 0):
            self.node.get_logger().warning(f'fly_to rejected: timeout {timeout} s')
            return GoalResponse.REJECT
        error = self._submit(f'fly_to [{goal[0]:g}, {goal[1]:g}]',
                             lambda c, *_: c.go_to(goal, tol))
        if error is not None:
            return GoalResponse.REJECT
        self._preempt('a new fly_to goal')
        self._flight = {'timeout': timeout, 'start': None, 'done': Future(), 'handle': None,
                        'next_feedback': None}
        return GoalResponse.ACCEPT

    async def _execute(self, handle):
        flight = self._flight
        flight['handle'] = handle
        outcome, message, summary = await flight['done']
        result = FlyTo.Result(outcome=outcome, message=message, **summary)
        if outcome == FlyTo.Result.ARRIVED:
            handle.succeed()
        elif outcome == FlyTo.Result.CANCELED:
            handle.canceled()
        else:
            handle.abort()
        return result

    def _preempt(self, by):
        if self._flight is not None and not self._flight['done'].done():
            self._finish(FlyTo.Result.PREEMPTED, f'preempted by {by}')

    def _finish(self, outcome, message):
        flight, self._flight = self._flight, None
        flight['done'].set_result((outcome, message, flight.get('summary', {
            'elapsed_s': 0.0, 'at_goal': 0, 'farthest_m': math.nan})))

    # -- the simulator's step -------------------------------------------------------------------

    def apply(self, t_s, position, mission=None):
        """Apply the queued commands, then ``mission`` (a MissionRunner), at ``t_s``.

        At the state of sim time ``t_s``, before it is published; each leg that ended is a
        ``LEG_END`` event.
        """
        queue, self._queue = self._queue, []
        node = self.node
        if mission is not None:
            done = len(mission.results)
            mission.update(t_s, position)
            for leg in mission.results[done:]:
                node.get_logger().info(f"leg {leg['leg']} {leg['kind']}: {leg['outcome']} "
                                       f"after {leg['duration_s']:.2f} s")
                node.event(SwarmEvent.LEG_END, detail=json.dumps(leg))
        for description, fn in queue:
            try:
                fn(node.commander, t_s, position)
            except CommandError as error:   # the world changed since it was checked
                node.get_logger().warning(f'{description} rejected at {t_s:.2f} s: {error}')
                node.event(SwarmEvent.COMMAND_REJECTED, detail=f'{description}: {error}')
                continue
            node.get_logger().info(f'{description} at {t_s:.3f} s')
            node.event(SwarmEvent.COMMAND, detail=description)

    def after_state(self, t_s, position, contact):
        """Report on the fly_to goal in flight after the state of ``t_s``.

        ``contact``: a drone touched another or an obstacle in the step that led to it.
        """
        flight = self._flight
        if flight is None or flight['handle'] is None or self._queue:
            return   # not accepted yet, or its go_to not applied yet
        if flight['start'] is None:
            flight['start'] = flight['next_feedback'] = t_s
        world = self.node.commander.world
        distance = np.linalg.norm(position[:, :2] - world.goal[:2], axis=1)
        elapsed = round(t_s - flight['start'], 6)
        at_goal = int((distance <= world.goal_tolerance).sum())
        flight['summary'] = {'elapsed_s': elapsed, 'at_goal': at_goal,
                             'farthest_m': float(distance.max())}
        handle = flight['handle']
        if t_s >= flight['next_feedback'] - 1e-9:
            flight['next_feedback'] += 1.0
            handle.publish_feedback(FlyTo.Feedback(
                at_goal=at_goal, n_drones=len(distance), farthest_m=float(distance.max()),
                elapsed_s=elapsed))
        if handle.is_cancel_requested:
            self._hover(position, 'fly_to canceled')
            self._finish(FlyTo.Result.CANCELED, 'canceled: hovering in place')
        elif at_goal == len(distance):
            self._finish(FlyTo.Result.ARRIVED, f'every drone within {world.goal_tolerance:g} m')
        elif contact:
            self._hover(position, 'fly_to stopped by a contact')
            self._finish(FlyTo.Result.CONTACT, 'a drone touched another drone or an obstacle: '
                                               'hovering in place')
        elif elapsed >= flight['timeout'] - 1e-9:
            self._finish(FlyTo.Result.TIMED_OUT, f'not every drone arrived within '
                                                 f"{flight['timeout']:g} s")

    def _hover(self, position, why):
        centre = position[:, :2].mean(axis=0)
        self._queue.append((f'{why}: hover at [{centre[0]:.2f}, {centre[1]:.2f}]',
                            lambda c, *_: c.go_to(centre)))
