"""Commanding the swarm at run time through the real graph: services, the goal topic, the action.

One open-ended lockstep run (``swarm_up --scenario ground_start --until-stopped --compose``)
serves the first test, which commands it as a user's node would: take-off, the fly_to action
with its feedback and a cancel, a goal on /swarm/goal that reaches every drone's controller on
its next tick, obstacles added and removed, landing, and every bad input (each rejected with its
reason while the swarm keeps its last command). The mission tests fly ``six_legs`` one process
per node and in-process, and compare them.
"""

import json
import math
from pathlib import Path
import shutil
import signal
import subprocess

import numpy as np
import pytest
from test_graph import swarm_up  # tests/test_graph.py

from swarm_sim.core.mission import LANDED_Z


PID_HZ, CTRL_HZ, N = 40, 5, 5


class Client:
    """The test's node: command clients, and what it hears of the swarm."""

    def __init__(self, context, executor):
        from geometry_msgs.msg import PointStamped
        import rclpy
        from rclpy.action import ActionClient

        from swarm_msgs.action import FlyTo
        from swarm_msgs.msg import MotorCommand, SwarmEvent, SwarmState, World
        from swarm_msgs.srv import AddObstacle, Land, RemoveObstacle, Takeoff
        from swarm_sim.ros import qos

        self.node = rclpy.create_node('commands_test', context=context)
        self.executor = executor
        executor.add_node(self.node)
        node = self.node
        self.takeoff = node.create_client(Takeoff, '/all/takeoff')
        self.land = node.create_client(Land, '/all/land')
        self.land_one = node.create_client(Land, '/drone2/land')
        self.add = node.create_client(AddObstacle, '/swarm/add_obstacle')
        self.remove = node.create_client(RemoveObstacle, '/swarm/remove_obstacle')
        self.fly_to = ActionClient(node, FlyTo, '/swarm/fly_to')
        self.goal_pub = node.create_publisher(PointStamped, '/swarm/goal', 10)
        self.state = None
        self.positions = {}   # step -> (N, 3): every state heard
        self.events = []
        self.observed = {i: [] for i in range(N)}   # (stamp ns, goal xy, obstacles) per tick
        self.rpm = []
        node.create_subscription(SwarmState, '/swarm/states', self._on_state,
                                 qos.recording_qos('lockstep'))
        node.create_subscription(SwarmEvent, '/swarm/events', self.events.append, qos.EVENTS)
        node.create_subscription(MotorCommand, '/drone0/motor_rpm', self.rpm.append, qos.COMMAND)
        for i in range(N):
            node.create_subscription(
                World, f'/drone{i}/observed_world',
                lambda m, i=i: self.observed[i].append(
                    (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                     (m.goal.x, m.goal.y), len(m.obstacle_radii))),
                qos.state_qos('lockstep'))
        self.types = {'FlyTo': FlyTo, 'PointStamped': PointStamped, 'Takeoff': Takeoff,
                      'Land': Land, 'AddObstacle': AddObstacle, 'RemoveObstacle': RemoveObstacle,
                      'SwarmEvent': SwarmEvent}

    def _on_state(self, msg):
        position = np.array(msg.positions).reshape(-1, 3)
        self.positions[msg.step] = position
        if self.state is None or msg.step > self.state[0]:
            self.state = (msg.step, position)

    def spin_until(self, done, timeout_s=60.0):
        import time

        deadline = time.monotonic() + timeout_s
        while not done():
            assert time.monotonic() < deadline, 'timed out'
            self.executor.spin_once(timeout_sec=0.05)

    def call(self, client, **fields):
        client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(client.srv_type.Request(**fields))
        self.spin_until(future.done)
        return future.result()

    def send_goal(self, x, y, **fields):
        from geometry_msgs.msg import Point

        feedback = []
        self.fly_to.wait_for_server(timeout_sec=30.0)
        future = self.fly_to.send_goal_async(
            self.types['FlyTo'].Goal(goal=Point(x=float(x), y=float(y)), **fields),
            feedback_callback=lambda m: feedback.append(m.feedback))
        self.spin_until(future.done)
        return future.result(), feedback

    def result(self, handle):
        future = handle.get_result_async()
        self.spin_until(future.done)
        return future.result().result

    def publish_goal(self, x, y, frame='world'):
        msg = self.types['PointStamped']()
        msg.header.frame_id, msg.point.x, msg.point.y = frame, float(x), float(y)
        self.spin_until(lambda: self.goal_pub.get_subscription_count() > 0)
        self.goal_pub.publish(msg)

    def event(self, kind, after=0, detail=''):
        """Return the first event of ``kind`` at index ``after`` or later whose detail starts
        with ``detail``, spinning for it."""
        found = []

        def seen():
            found[:] = [e for e in self.events[after:]
                        if e.kind == kind and e.detail.startswith(detail)]
            return bool(found)

        self.spin_until(seen)
        return found[0]

    def heights(self):
        return self.state[1][:, 2]


@pytest.fixture
def running(tmp_path):
    """An open-ended lockstep run on the ground, composed; stopped with SIGINT after the test."""
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--scenario',
               'ground_start', '--until-stopped', '--compose', '--quiet', '--output',
               str(tmp_path / 'run')]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield process, tmp_path / 'run'
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()


def test_the_swarm_takes_off_flies_to_goals_around_obstacles_and_lands_on_command(
        running, ros_context, executor):
    process, out = running
    c = Client(ros_context, executor)
    t = c.types
    c.spin_until(lambda: c.state is not None)
    # Bad input first: each rejected with the reason, and the swarm stays on the ground.
    reply = c.call(c.land)
    assert not reply.success and 'land needs every drone asked to be in the air' in reply.message
    reply = c.call(c.takeoff, height=50.0)
    assert not reply.success and 'height must lie between' in reply.message
    handle, _ = c.send_goal(math.nan, 1.0)
    assert not handle.accepted
    handle, _ = c.send_goal(40.0, 1.0)
    assert not handle.accepted
    assert (c.heights() < 0.05).all()

    reply = c.call(c.takeoff, height=0.5, duration=2.0)
    assert reply.success, reply.message
    c.spin_until(lambda: (c.heights() > 0.45).all())

    # fly_to: accepted, feedback at least once per sim second, every drone arrives.
    handle, feedback = c.send_goal(1.0, 1.5, tolerance=0.75)
    assert handle.accepted
    result = c.result(handle)
    assert result.outcome == t['FlyTo'].Result.ARRIVED, result.message
    assert result.at_goal == N and result.farthest_m <= 0.75
    assert len(feedback) >= math.floor(result.elapsed_s) and feedback[0].n_drones == N
    assert all(b.elapsed_s - a.elapsed_s == pytest.approx(1.0)
               for a, b in zip(feedback, feedback[1:], strict=False))

    # A goal on the topic reaches every controller on its next tick (lockstep): every drone's
    # observed_world stamped at the first tick at or after the command's step has it.
    mark = len(c.events)
    c.publish_goal(-1.0, 3.0)
    applied = c.event(t['SwarmEvent'].COMMAND, mark, '/swarm/goal')
    t_ns = applied.header.stamp.sec * 10**9 + applied.header.stamp.nanosec
    tick_ns = 10**9 // CTRL_HZ
    first_tick = -(-t_ns // tick_ns) * tick_ns
    c.spin_until(lambda: all(any(s >= first_tick for s, *_ in c.observed[i]) for i in range(N)))
    for i in range(N):
        views = dict((s, goal) for s, goal, _ in c.observed[i])
        assert views[first_tick] == (-1.0, 3.0), (i, first_tick, views.get(first_tick))
        assert views[first_tick - tick_ns] != (-1.0, 3.0)
    # A goal in another frame is rejected, with the reason on /swarm/events.
    mark = len(c.events)
    c.publish_goal(3.0, 3.0, frame='map')
    rejected = c.event(t['SwarmEvent'].COMMAND_REJECTED, mark)
    assert "frame 'map'" in rejected.detail

    # Obstacles: one on a drone is rejected; one beside the swarm reaches every drone's view.
    here = c.state[1]
    reply = c.call(c.add, shape=1, centre=_point(*here[0, :2]), radius=0.3, height=2.0)
    assert not reply.success and 'would stand on drone' in reply.message
    reply = c.call(c.add, shape=1, centre=_point(1.0, -2.0), radius=0.3, height=2.0)
    assert reply.success and reply.index == 0, reply.message
    step = c.state[0]
    c.spin_until(lambda: all(c.observed[i][-1][0] > (step + 2 * PID_HZ // CTRL_HZ)
                             * 10**9 // PID_HZ for i in range(N)))
    assert all(c.observed[i][-1][2] == 1 for i in range(N))
    reply = c.call(c.remove, index=4)
    assert not reply.success and 'no obstacle 4' in reply.message
    assert c.call(c.remove, index=0).success

    # Cancel: the swarm hovers where it is, and the result says so.
    handle, feedback = c.send_goal(3.5, -2.0, timeout=60.0)
    assert handle.accepted
    c.spin_until(lambda: len(feedback) >= 2)
    cancel = handle.cancel_goal_async()
    c.spin_until(cancel.done)
    result = c.result(handle)
    assert result.outcome == t['FlyTo'].Result.CANCELED, result.message

    # Landing: every drone on the ground, within 0.1 m of below where it was when its descent
    # began (the first controller tick after the step the command took effect at; the swarm
    # still flies while the request travels), rotors stopped.
    mark = len(c.events)
    assert c.call(c.land, duration=2.0).success
    applied = c.event(t['SwarmEvent'].COMMAND, mark, 'land all')
    ticks = PID_HZ // CTRL_HZ
    begins = (applied.step // ticks + 1) * ticks
    c.spin_until(lambda: begins in c.positions)
    above = c.positions[begins][:, :2]
    c.spin_until(lambda: (c.heights() <= LANDED_Z).all())
    mark = len(c.rpm)
    c.spin_until(lambda: len(c.rpm) > mark + 10)
    assert all(list(m.rpm) == [0.0] * 4 for m in c.rpm[mark:])
    assert np.linalg.norm(c.state[1][:, :2] - above, axis=1).max() <= 0.1
    reply = c.call(c.land_one)
    assert not reply.success and 'landed' in reply.message

    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr[-3000:]
    summary = json.loads((Path(out) / 'summary.json').read_text())
    assert summary['completed'] and summary['collisions'] == 0 and summary['until_stopped']
    c.node.destroy_node()


def _point(x, y):
    from geometry_msgs.msg import Point

    return Point(x=float(x), y=float(y))


@pytest.mark.xdist_group('graph_flights')
def test_a_mission_flies_one_process_per_node_as_in_process_to_the_last_bit(tmp_path):
    ros = swarm_up(tmp_path / 'ros', '--scenario', 'ground_start', '--mission', 'six_legs')
    inproc = swarm_up(tmp_path / 'inproc', '--scenario', 'ground_start', '--mission',
                      'six_legs', '--transport', 'inproc')
    for result, summary, _ in (ros, inproc):
        assert result.returncode == 0, result.stderr[-3000:]
        assert summary['completed'] and summary['collisions'] == 0
        assert summary['late_inputs'] == 0
        legs = summary['legs']
        assert [leg['outcome'] for leg in legs] == ['arrived', 'arrived', 'done', 'arrived',
                                                    'done', 'landed']
        assert all(leg['at_goal'] == N for leg in legs[1:])
        assert legs[-1]['drift_m'] <= 0.1 and legs[-1]['max_height_m'] <= LANDED_Z
    np.testing.assert_array_equal(ros[2]['position'], inproc[2]['position'])
    assert ros[1]['legs'] == inproc[1]['legs']


@pytest.mark.parametrize('text, message', [
    ('mission:\n  - fly: {goal: [1, 1]}\n', "unknown leg 'fly' (allowed: takeoff, land, go_to"),
    ('mission:\n  - go_to: {goal: [1, 1], speed: 2}\n',
     "unknown key 'speed' (allowed: goal, tolerance, timeout)"),
])
def test_a_mission_with_an_unknown_key_exits_2_before_anything_starts(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    result, summary, _ = swarm_up(tmp_path / 'out', '--scenario', 'ground_start', '--mission',
                                  str(path))
    assert result.returncode == 2 and summary is None
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / 'out').exists()
