"""The recorder of ``swarm_up --record``: schemas checked first, a complete rosbag2 bag or none.

The bag is read back three ways: with the ``mcap`` reader and its ROS 2 decoder (what Foxglove
does), with ``rosbags`` (the pure-Python rosbag2 reader, as a user's analysis script would), and
through ``markers_view``.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from swarm_testing import spin_until

from swarm_msgs.msg import MotorCommand
from swarm_sim.ros import qos
from swarm_sim.ros.recorder import GRAPH_MESSAGE_TYPES, McapRecorder


def _swarm_up(out, *args, env=None, timeout=300):
    command = [sys.executable, '-m', 'swarm_sim.tools.swarm_up', '--quiet', '--output', str(out),
               *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=Path(out).parent)


def _without_ros_prefixes(environ):
    """Return ``environ`` with every AMENT_PREFIX_PATH entry that holds rcl_interfaces dropped."""
    entries = environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    index = Path('share', 'ament_index', 'resource_index', 'packages', 'rcl_interfaces')
    kept = [entry for entry in entries if entry and not (Path(entry) / index).is_file()]
    assert len(kept) < len([e for e in entries if e]), 'no ROS prefix on AMENT_PREFIX_PATH'
    return dict(environ, AMENT_PREFIX_PATH=os.pathsep.join(kept))


def _read_mcap(bag):
    """Return (summary, [(topic, schema name, decoded message), ...]) of a complete bag's MCAP."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, = Path(bag).glob('*.mcap')
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        messages = [(channel.topic, schema.name, msg)
                    for schema, channel, _, msg in reader.iter_decoded_messages()]
    return summary, messages


def test_record_without_the_ros_schemas_fails_before_starting_anything(tmp_path):
    # The venv (the ROS wheels' share/) off AMENT_PREFIX_PATH: rcl_interfaces, std_msgs, ...
    # are not found. Seen: a traceback and a 47-byte recording.mcap no reader opens.
    out = tmp_path / 'rec'
    result = _swarm_up(out, '--compose', '--record', '--duration', '1', '--drones', '1',
                       '--controller', 'boids', env=_without_ros_prefixes(os.environ),
                       timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr[-3000:]
    assert lines[0].startswith('error: --record: '), lines
    assert 'rcl_interfaces/msg/Log' in lines[0], lines   # the type, the missing package,
    assert re.search(r'packages [^;]*\brcl_interfaces\b[^;]* are not on AMENT_PREFIX_PATH',
                     lines[0]), lines
    assert 'source scripts/setup.bash' in lines[0], lines   # and what to do about it
    # Nothing written: not the run folder, so no recording/ nor a partial one either.
    assert not out.exists(), sorted(p.name for p in out.iterdir())


def test_recorded_flight_reads_back_completely(tmp_path):
    out = tmp_path / 'rec'
    result = _swarm_up(out, '--compose', '--record', '--video', '--duration', '2', '--drones',
                       '3', '--controller', 'boids')
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir() if 'record' in p.name) == ['recording']
    assert sorted(p.name for p in (out / 'recording').iterdir()) == \
        ['metadata.yaml', 'recording_0.mcap']   # as `ros2 bag record -s mcap -o recording`
    from PIL import Image

    with Image.open(out / 'flight.gif') as video:   # --video: a frame per tick, 0..2 s
        assert video.n_frames == 11
    summary, messages = _read_mcap(out / 'recording')
    assert summary is not None, 'no summary section: the file was not finished'
    assert summary.statistics.message_count == len(messages) > 0   # every message decoded
    per_channel = {summary.channels[c].topic: n
                   for c, n in summary.statistics.channel_message_counts.items()}
    topics = {topic for topic, _, _ in messages}
    assert {'/clock', '/swarm/states', '/swarm/world', '/drone0/odom', '/drone2/motor_rpm',
            '/rosout', '/parameter_events'} <= topics, sorted(topics)
    assert all(per_channel[t] == sum(1 for m in messages if m[0] == t) for t in topics)
    # Every type the graph carried is one swarm_up checks before it starts (recorder.py).
    schemas = {name for _, name, _ in messages}
    assert schemas <= set(GRAPH_MESSAGE_TYPES), schemas   # rosbag2's names: pkg/msg/Type
    _check_with_rosbags(out / 'recording', per_channel)

    # /swarm/states against states.npz: the recorder subscribes once it discovers the topic,
    # so it may miss the first steps (composed, step 0 is often answered before its scan);
    # from then on it has every step (reliable, depth 1000) up to the last one, each equal to
    # the state swarm_up recorded, and re-publications of a step (a lockstep resend, the
    # heartbeat after the end) are whole copies of it.
    states = np.load(out / 'states.npz')
    n_states = len(states['t'])
    assert n_states == 2 * 40 + 1   # 2 s at 40 Hz, steps 0..80
    recorded = {}
    for topic, _, msg in messages:
        if topic == '/swarm/states':
            position = np.array(msg.positions).reshape(-1, 3)
            assert list(msg.ids) == [0, 1, 2]
            if msg.step in recorded:
                np.testing.assert_array_equal(recorded[msg.step], position)
            recorded[msg.step] = position
    steps = sorted(recorded)
    assert steps == list(range(steps[0], n_states)), steps
    assert len(steps) >= n_states // 2, steps
    for k in steps:
        np.testing.assert_array_equal(recorded[k], states['position'][k])

    # /swarm/markers (--record turns them on): one MarkerArray per controller tick, each drone's
    # sphere where states.npz has it at that step and its arrow its velocity.
    markers = [msg for topic, _, msg in messages if topic == '/swarm/markers']
    assert len(markers) >= 5, len(markers)   # ticks at 0.0, 0.2, ... 2.0 s
    for array in markers:
        stamp = array.markers[0].header.stamp
        k = round((stamp.sec + stamp.nanosec * 1e-9) * 40)
        assert k % 8 == 0
        by_ns = {}
        for m in array.markers:
            assert m.header.frame_id == 'world'
            by_ns.setdefault(m.ns, {})[m.id] = m
        assert sorted(by_ns['drones']) == [0, 1, 2]
        for i, m in by_ns['drones'].items():
            p = m.pose.position
            np.testing.assert_array_equal([p.x, p.y, p.z], states['position'][k, i])
            tail, head = by_ns['velocity'][i].points
            np.testing.assert_allclose([head.x - tail.x, head.y - tail.y, head.z - tail.z],
                                       states['velocity'][k, i], atol=1e-12)
            assert by_ns['labels'][i].text == str(i)
        assert set(by_ns) >= {'goal', 'goal_tolerance', 'trails', 'obstacles'}
    # Drone 0's view comes once its relay's first observation arrived (a tick or so late).
    assert sum(any(m.ns == 'perceived' for m in a.markers) for a in markers) >= len(markers) - 2

    # The headless 3D view of a frame (docs/live.md's picture is drawn so).
    from swarm_sim.tools import markers_view

    picture = tmp_path / 'markers.png'
    assert markers_view.main([str(out / 'recording'), '--time', '1.0',
                              '--output', str(picture)]) == 0
    with Image.open(picture) as image:
        assert image.size == (880, 660)
        colours = np.unique(np.asarray(image.convert('RGB')).reshape(-1, 3), axis=0)
        assert len(colours) > 50   # drawn, not blank


def _check_with_rosbags(bag, per_channel):
    """Open ``bag`` with rosbags as an analysis script would: topics, types, counts, messages."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)   # swarm_msgs come from the bag's schemas
    with AnyReader([bag], default_typestore=typestore) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert reader.message_count == sum(per_channel.values())
        # metadata.yaml's counts (a channel without a message is in neither MCAP statistics)
        assert {t: n for t, (_, n) in topics.items() if n} == per_channel
        assert topics['/swarm/states'][0] == 'swarm_msgs/msg/SwarmState'
        assert topics['/drone0/odom'][0] == 'nav_msgs/msg/Odometry'
        latched = next(c for c in reader.connections if c.topic == '/swarm/world')
        assert latched.ext.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
        decoded = {}
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            decoded.setdefault(connection.topic, []).append(msg)
        assert sum(map(len, decoded.values())) == reader.message_count
    world = decoded['/swarm/world'][-1]
    assert (world.goal.x, world.goal.y) == (3.0, 3.0), world.goal   # the deployment scenario
    steps = [m.step for m in decoded['/swarm/states']]
    assert steps[-1] == 80 and len(decoded['/drone2/motor_rpm']) > 40


def _motor_publisher(ros_context, executor):
    probe = rclpy.create_node('recorder_probe', context=ros_context)
    executor.add_node(probe)
    return probe, probe.create_publisher(MotorCommand, '/test/motor_rpm', qos.COMMAND)


def test_recording_gets_its_name_only_once_finished(ros_context, executor, tmp_path):
    node = rclpy.create_node('recorder', context=ros_context)
    executor.add_node(node)
    probe, publisher = _motor_publisher(ros_context, executor)
    path = tmp_path / 'recording'
    path.mkdir()
    (path / 'recording_0.mcap').write_bytes(b'an earlier run')
    recorder = McapRecorder(node, path, scan_period_s=0.1)
    assert not path.exists()   # the earlier run's is gone; this one's is not finished yet
    assert recorder.partial_path == tmp_path / '.recording.part'
    assert (recorder.partial_path / 'recording_0.mcap').exists()

    def published():
        publisher.publish(MotorCommand(step=1, drone_id=0))
        return recorder.count >= 3

    assert spin_until(executor, published, timeout_s=30.0)
    assert not path.exists()
    assert recorder.close() is True
    assert path.exists() and not recorder.partial_path.exists()
    assert (path / 'metadata.yaml').exists() and recorder.mcap_path.exists()
    summary, messages = _read_mcap(path)
    assert summary.statistics.message_count == len(messages) >= 3
    assert any(topic == '/test/motor_rpm' and msg.drone_id == 0 for topic, _, msg in messages)
    recorder.close()   # again: nothing changes
    assert path.exists()


def test_recording_after_an_error_elsewhere_is_finished_and_kept(ros_context, tmp_path):
    # Ctrl-C reaches swarm_up as rclpy's ExternalShutdownException: what was recorded stays.
    node = rclpy.create_node('recorder', context=ros_context)
    path = tmp_path / 'recording'
    with pytest.raises(RuntimeError), McapRecorder(node, path):
        raise RuntimeError('the flight failed')
    summary, _ = _read_mcap(path)
    assert summary is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ['recording']


def test_recorder_that_failed_to_write_leaves_no_recording(ros_context, executor, tmp_path):
    node = rclpy.create_node('recorder', context=ros_context)
    executor.add_node(node)
    probe, publisher = _motor_publisher(ros_context, executor)
    path = tmp_path / 'recording'
    recorder = McapRecorder(node, path, scan_period_s=0.1)

    def disk_full(**kwargs):
        raise OSError(28, 'No space left on device')

    recorder._writer.add_message = disk_full

    def published():
        publisher.publish(MotorCommand(step=1, drone_id=0))
        return False

    with pytest.raises(OSError, match='No space'):
        spin_until(executor, published, timeout_s=30.0)
    kept = recorder.close()
    assert list(tmp_path.iterdir()) == []   # neither recording/ nor the partial folder
    assert kept is False


def test_aborted_recording_leaves_nothing(ros_context, tmp_path):
    node = rclpy.create_node('recorder', context=ros_context)
    recorder = McapRecorder(node, tmp_path / 'recording')
    recorder.abort()
    assert list(tmp_path.iterdir()) == []
    assert recorder.close() is False


def test_type_without_schema_at_run_time_is_logged_once_and_skipped(ros_context, executor,
                                                                    tmp_path, monkeypatch):
    # rcl_interfaces (every node's /rosout and /parameter_events) missing from the ament index
    # only: PackageNotFoundError is a KeyError, which the scan once let through and crashed on.
    from ament_index_python import packages

    real = packages.get_package_share_directory

    def share(package, *args, **kwargs):
        if package == 'rcl_interfaces':
            raise packages.PackageNotFoundError(f"package '{package}' not found")
        return real(package, *args, **kwargs)

    monkeypatch.setattr(packages, 'get_package_share_directory', share)
    node = rclpy.create_node('recorder', context=ros_context)
    executor.add_node(node)
    warnings = []

    class Logger:
        def warning(self, text):
            warnings.append(text)

    monkeypatch.setattr(node, 'get_logger', Logger)
    probe, publisher = _motor_publisher(ros_context, executor)
    path = tmp_path / 'recording'
    recorder = McapRecorder(node, path, scan_period_s=0.05)

    def published():
        publisher.publish(MotorCommand(step=1, drone_id=0))
        return recorder.count >= 3 and '/rosout' in recorder.skipped

    assert spin_until(executor, published, timeout_s=30.0)
    spin_until(executor, lambda: False, timeout_s=0.5)   # ten more scans
    assert recorder.close() is True
    assert set(recorder.unrecordable) == {'rcl_interfaces/msg/Log',
                                          'rcl_interfaces/msg/ParameterEvent'}
    assert len(warnings) == 2, warnings   # once per type, not once per scan
    assert all('rcl_interfaces' in text for text in warnings)
    _, messages = _read_mcap(path)
    topics = {topic for topic, _, _ in messages}   # (and whatever else the domain publishes)
    assert '/test/motor_rpm' in topics and not topics & {'/rosout', '/parameter_events'}, topics
