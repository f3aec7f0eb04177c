"""``swarm_up --foxglove``: the live server, watched by a real Foxglove WebSocket client.

The client speaks the protocol as the Foxglove app does: it reads the server's ``advertise``
messages, subscribes to ``/swarm/markers`` and ``/drone0/odom``, and decodes the binary message
frames (CDR) with the ``ros2msg`` schemas the server advertised. What it decodes is checked
against the flight's ``states.npz``.
"""

import json
import shutil
import signal
import socket
import struct
import subprocess
import threading
import time

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from websockets.sync.client import connect


SUBPROTOCOL = 'foxglove.sdk.v1'   # what foxglove-sdk's server speaks (and the Foxglove app)
MESSAGE_DATA = 0x01               # opcode of a binary message frame
WANTED = ('/swarm/markers', '/drone0/odom')
PID_HZ = 40


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class Client(threading.Thread):
    """Connects (retrying until the server is up), subscribes, decodes until the server closes."""

    def __init__(self, port, timeout_s=240.0):
        super().__init__(daemon=True)
        self.port, self.timeout_s = port, timeout_s
        self.channels = {}   # channel id -> advertised channel
        self.decoded = {topic: [] for topic in WANTED}
        self.error = None

    def run(self):
        try:
            self._run()
        except Exception as error:  # noqa: BLE001 - reported by the test
            self.error = error

    def _run(self):
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                ws = connect(f'ws://127.0.0.1:{self.port}', subprotocols=[SUBPROTOCOL],
                             open_timeout=2)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        factory, decoders, subscriptions = DecoderFactory(), {}, {}
        with ws:
            assert ws.subprotocol == SUBPROTOCOL
            for frame in ws:   # ends when the server closes the connection
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op['op'] != 'advertise':
                        continue
                    for channel in op['channels']:
                        self.channels[channel['id']] = channel
                        if channel['topic'] not in WANTED:
                            continue
                        schema = Schema(id=channel['id'], name=channel['schemaName'],
                                        encoding=channel['schemaEncoding'],
                                        data=channel['schema'].encode())
                        decoders[channel['id']] = factory.decoder_for(channel['encoding'],
                                                                      schema)
                        sid = len(subscriptions) + 1
                        subscriptions[sid] = channel
                        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': sid, 'channelId': channel['id']}]}))
                elif frame[0] == MESSAGE_DATA:
                    sid, _log_time = struct.unpack_from('<IQ', frame, 1)
                    channel = subscriptions[sid]
                    msg = decoders[channel['id']](frame[13:])
                    self.decoded[channel['topic']].append(msg)


def _step(stamp):
    return round((stamp.sec + stamp.nanosec * 1e-9) * PID_HZ)


@pytest.mark.serial   # it flies on the wall clock
@pytest.mark.timeout(400)
def test_live_server_streams_markers_and_odometry_of_the_flight(tmp_path):
    port = _free_port()
    client = Client(port)
    client.start()
    out = tmp_path / 'live'
    # In real time, as a user watches (README: --foxglove with --clock realtime): the flight
    # lasts its 8 s whatever the host's speed. In lockstep, a fast host flew the composed
    # 3-drone episode in about a second, before the server's topic scan (every 0.5 s) and the
    # client's subscription had caught up: the client decoded no /drone0/odom at all.
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--compose',
               '--foxglove', str(port), '--clock', 'realtime', '--drones', '3', '--duration',
               '8', '--noise', '0.3', '--filter-sigma', '0.3', '--output', str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f'connect to ws://localhost:{port}' in result.stderr
    client.join(timeout=60)
    assert not client.is_alive(), 'the server did not close the connection at the end'
    assert client.error is None, repr(client.error)
    topics = {c['topic'] for c in client.channels.values()}
    assert {'/swarm/states', '/swarm/world', '/clock', '/drone2/cmd_vel'} <= topics   # all
    assert all(c['encoding'] == 'cdr' and c['schemaEncoding'] == 'ros2msg'
               for c in client.channels.values())
    states = np.load(out / 'states.npz')

    odom = client.decoded['/drone0/odom']
    assert len(odom) >= 100, len(odom)   # 8 s at 40 Hz; the first steps may come before
    for msg in odom:
        k = _step(msg.header.stamp)
        p = msg.pose.pose.position
        np.testing.assert_array_equal([p.x, p.y, p.z], states['position'][k, 0])

    markers = client.decoded['/swarm/markers']
    assert len(markers) >= 20, len(markers)   # 41 ticks
    seen_view = 0
    for array in markers:
        by_ns = {}
        for m in array.markers:
            by_ns.setdefault(m.ns, {})[m.id] = m
        k = _step(array.markers[0].header.stamp)
        for i, m in by_ns['drones'].items():
            p = m.pose.position
            np.testing.assert_array_equal([p.x, p.y, p.z], states['position'][k, i])
        if 'perceived' not in by_ns:
            continue
        seen_view += 1
        # Drone 0's view of drones 1 and 2, through a relay of sigma 0.3 and its filter: near
        # the truth, never on it, each inside a margin at least the shield's distance.
        view = np.array([[q.x, q.y] for q in by_ns['perceived'][0].points])
        assert view.shape == (2, 2)
        # The view may be a tick old: compare with the truth of the last 8 steps, clipped at the
        # episode start (a negative start would wrap round to the end and leave nothing).
        truth = states['position'][max(0, k - 8):k + 1, 1:, :2]
        error = np.min(np.linalg.norm(truth - view[None], axis=2), axis=0)
        assert np.all(error < 1.5) and np.all(error > 0), error
        ring = np.array([[q.x, q.y] for q in by_ns['perceived_margin'][0].points])
        radii = np.linalg.norm(ring.reshape(2, -1, 2) - view[:, None], axis=2)   # 2 circles
        assert np.all(radii >= 0.25 - 1e-9), radii.min()
    assert seen_view >= len(markers) - 2


CLIENT_MESSAGE_DATA = 0x01   # opcode of a client's binary message frame


def _publish_points(port, points, timeout_s=120.0):
    """Connect as the Foxglove app does and publish ``points`` [(topic, encoding, x, y)]."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ws = connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL], open_timeout=2)
            break
        except OSError:
            assert time.monotonic() < deadline, 'the live server did not come up'
            time.sleep(0.1)
    with ws:
        info = json.loads(ws.recv(timeout=10))
        assert info['op'] == 'serverInfo' and 'clientPublish' in info['capabilities'], info
        channels = [{'id': i + 1, 'topic': topic, 'encoding': encoding,
                     'schemaName': 'geometry_msgs/msg/PointStamped'}
                    for i, (topic, encoding, _, _) in enumerate(points)]
        ws.send(json.dumps({'op': 'advertise', 'channels': channels}))
        time.sleep(1.0)   # the server creates the ROS publishers; discovery matches them
        for i, (_, encoding, x, y) in enumerate(points):
            if encoding == 'json':
                payload = json.dumps({'header': {'frame_id': 'world'},
                                      'point': {'x': x, 'y': y, 'z': 0.0}}).encode()
            else:
                msg = PointStamped()
                msg.header.frame_id, msg.point.x, msg.point.y = 'world', x, y
                payload = serialize_message(msg)
            ws.send(struct.pack('<BI', CLIENT_MESSAGE_DATA, i + 1) + payload)
            time.sleep(1.5)


@pytest.mark.timeout(300)
def test_a_point_published_in_foxglove_becomes_the_swarms_goal(tmp_path, ros_context,
                                                               executor):
    import rclpy

    from swarm_msgs.msg import World
    from swarm_sim.ros import qos

    port = _free_port()
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--compose',
               '--foxglove', str(port), '--scenario', 'ground_start', '--until-stopped',
               '--clock', 'realtime', '--output', str(tmp_path / 'run')]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    node = rclpy.create_node('goal_probe', context=ros_context)
    executor.add_node(node)
    goals = []
    node.create_subscription(World, '/swarm/world', lambda m: goals.append(
        (m.version, round(m.goal.x, 6), round(m.goal.y, 6))), qos.LATCHED_READER)
    try:
        publisher = threading.Thread(target=_publish_points, args=(port, [
            ('/clicked_point', 'cdr', 2.0, 1.0), ('/swarm/goal', 'json', -1.5, 2.5)]))
        publisher.start()
        deadline = time.monotonic() + 120
        while not any(g[1:] == (-1.5, 2.5) for g in goals):
            assert time.monotonic() < deadline, goals
            executor.spin_once(timeout_sec=0.05)
        publisher.join(timeout=30)
        versions = {g[1:]: g[0] for g in goals}
        assert versions[2.0, 1.0] >= 1 and versions[-1.5, 2.5] > versions[2.0, 1.0], goals
    finally:
        node.destroy_node()
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr[-3000:]
