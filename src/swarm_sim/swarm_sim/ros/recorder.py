"""Record every topic of the graph as a rosbag2 bag (``metadata.yaml`` and one MCAP file).

The bag is laid out as ``ros2 bag record -s mcap`` lays it out: Foxglove, the ``mcap`` tools,
``ros2 bag`` and the pure-Python ``rosbags`` reader open it.

Serialized messages are written as they arrive (raw CDR, no deserialization), with the
``ros2msg`` schema of each type assembled from the ``.msg`` files of the ament index the way
rosbag2 does (the files parsed by ``rosidl_adapter``; read back with ``mcap_ros2`` and
``rosbags``, see the tests), named ``pkg/msg/Type`` as rosbag2 names them. Topics are
discovered while the graph runs; each subscription mirrors the reliability and durability of
the topic's publishers, so latched topics are recorded too, and the publishers' QoS profiles go
into the channel's and the bag's metadata (rosbag2's ``offered_qos_profiles``).

``swarm_up --record`` calls :func:`check_schemas` before it starts a node, so an environment
whose ament index lacks a package of :data:`GRAPH_MESSAGE_TYPES` fails at once, in one line;
a type met at run time whose schema cannot be assembled is logged once and not recorded. The
bag is written under a temporary name beside its own and renamed once finished: the run folder
holds a complete bag or none.
"""

import contextlib
import importlib
import os
from pathlib import Path
import shutil
import sys
import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


#: Every message type the stack's graph carries: the types of its nodes' ``create_publisher``
#: calls, and rclpy's own ``/rosout`` and ``/parameter_events`` of every node.
GRAPH_MESSAGE_TYPES = (
    'rcl_interfaces/msg/Log',                 # /rosout (every node)
    'rcl_interfaces/msg/ParameterEvent',      # /parameter_events (every node)
    'rosgraph_msgs/msg/Clock',                # /clock (sim_node)
    'nav_msgs/msg/Odometry',                  # /drone<i>/odom (sim_node)
    'geometry_msgs/msg/TwistStamped',         # /drone<i>/cmd_vel (the controllers)
    'diagnostic_msgs/msg/DiagnosticArray',    # /diagnostics (every node's Health)
    'swarm_msgs/msg/SwarmState',              # /swarm/states, /drone<i>/observed_states
    'swarm_msgs/msg/World',                   # /swarm/world, /drone<i>/observed_world
    'swarm_msgs/msg/SwarmEvent',              # /swarm/events (sim_node)
    'swarm_msgs/msg/SwarmMetrics',            # /swarm/metrics (metrics_node)
    'swarm_msgs/msg/MotorCommand',            # /drone<i>/motor_rpm (pid_node)
    'swarm_msgs/msg/NodeReady',               # /swarm/ready (relays, controllers, PIDs)
    'visualization_msgs/msg/MarkerArray',     # /swarm/markers (markers_node)
)

_SEPARATOR = '=' * 80


class SchemaError(LookupError):
    """The schema of a message type cannot be assembled (one line; ``package``: the missing one).

    A LookupError, as ament_index_python's PackageNotFoundError (a KeyError) is.
    """

    def __init__(self, message, ros_type, package=None):
        super().__init__(message)
        self.ros_type = ros_type
        self.package = package

    def __str__(self):
        return self.args[0]


def _msg_file(ros_type):
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

    try:
        package, kind, name = ros_type.split('/')
    except ValueError:
        raise SchemaError(f'{ros_type!r} is not a package/msg/Name type', ros_type) from None
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError:
        raise SchemaError(f"package '{package}' is not on AMENT_PREFIX_PATH", ros_type,
                          package) from None
    return Path(share) / kind / f'{name}.msg'


def _read_msg(ros_type):
    path = _msg_file(ros_type)
    try:
        return path.read_text()
    except (OSError, UnicodeError) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise SchemaError(f'cannot read {path}: {reason}', ros_type) from None


def _field_types(text, ros_type):
    """Yield the ``pkg/msg/Name`` types of the non-primitive fields of ``ros_type``'s ``.msg``.

    The text is parsed by rosidl_adapter, the parser of ROS's own interface generators.
    """
    from rosidl_adapter.parser import InvalidSpecification, parse_message_string

    package, _, name = ros_type.split('/')
    try:
        spec = parse_message_string(package, name, text)
    except (InvalidSpecification, ValueError) as error:
        raise SchemaError(f'{ros_type}: the .msg file does not parse: {error}', ros_type) \
            from None
    for field in spec.fields:
        if not field.type.is_primitive_type():
            yield f'{field.type.pkg_name}/msg/{field.type.type}'


def message_definition(ros_type):
    """Return the full ``ros2msg`` definition of ``pkg/msg/Name`` with its dependencies.

    Raises :class:`SchemaError` naming ``ros_type`` when a ``.msg`` file of it or of a type it
    uses cannot be found or read.
    """
    main = _read_msg(ros_type)
    parts, seen, queue = [main], {ros_type}, list(_field_types(main, ros_type))
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        try:
            text = _read_msg(dep)
        except SchemaError as error:
            raise SchemaError(f'{ros_type} uses {dep}: {error}', ros_type,
                              error.package) from None
        package, _, name = dep.split('/')
        parts.append(f'{_SEPARATOR}\nMSG: {package}/{name}\n{text}')
        queue.extend(_field_types(text, dep))
    return '\n'.join(parts)


def check_schemas(types=GRAPH_MESSAGE_TYPES):
    """Check that every type of ``types`` has a schema and a Python class: the recorder needs both.

    Raises :class:`SchemaError` otherwise, in one line: which types, what is wrong, what to do.
    """
    failures = []
    for ros_type in types:
        try:
            message_definition(ros_type)
            _message_class(ros_type)
        except SchemaError as error:
            failures.append(error)
    if not failures:
        return
    first = failures[0]
    more = f" (and {len(failures) - 1} more of the graph's types)" if len(failures) > 1 else ''
    missing = sorted({error.package for error in failures if error.package})
    if missing:
        what = (f"package{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                f"{'are' if len(missing) > 1 else 'is'} not on AMENT_PREFIX_PATH")
        todo = _prefix_hint(missing)
    else:
        what, todo = str(first), 'rebuild the workspace and source install/setup.bash'
    raise SchemaError(f'no schema for {first.ros_type}{more}: {what}; {todo}',
                      first.ros_type, first.package)


def _prefix_hint(packages):
    """Say what to do about ``packages`` missing from the ament index (a prefix that has them)."""
    for prefix in dict.fromkeys((os.environ.get('VIRTUAL_ENV'), sys.prefix, '/opt/ros/jazzy')):
        index = Path(prefix or '/nonexistent') / 'share' / 'ament_index' / 'resource_index'
        if prefix and all((index / 'packages' / package).is_file() for package in packages):
            if (Path(prefix) / 'setup.bash').is_file():
                return f'source {prefix}/setup.bash (then install/setup.bash) and rerun'
            return (f"they are in {prefix}: enter the workspace's environment with 'source "
                    "scripts/setup.bash' (it puts that prefix on AMENT_PREFIX_PATH) and rerun")
    return ("enter the workspace's environment with 'source scripts/setup.bash' (or source the "
            'ROS 2 setup.bash) and rerun')


class GraphTap:
    """Subscribes, serialized, to every topic of the graph as it appears; a base class.

    Every ``scan_period_s`` it looks for new topics with publishers; for each it assembles the
    type's ``ros2msg`` definition (:func:`message_definition`), asks :meth:`open_channel` for a
    channel, and hands each message's CDR bytes to :meth:`write`. Each subscription mirrors
    the reliability and durability of the topic's publishers, so latched topics come too. A
    topic whose type has no schema is logged once per type and skipped (:attr:`skipped`).
    """

    def __init__(self, node, scan_period_s=0.5, label='recorder'):
        self.node = node
        self.label = label
        self.scan_period_s = scan_period_s
        self._channels = {}
        self._definitions = {}
        self._subscriptions = []
        self._timer = None
        self._done = False     # closed: takes no more messages
        self.skipped = {}        # topic -> its type, which cannot be tapped
        self.unrecordable = {}   # type -> why (logged once)
        self.count = 0

    def start(self):
        """Scan now, and every ``scan_period_s`` from now on (wall time)."""
        from rclpy.clock import Clock, ClockType

        self._timer = self.node.create_timer(self.scan_period_s, self._scan,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._scan()

    def open_channel(self, topic, ros_type, definition, publishers):
        """Return the channel ``topic``'s messages go to (passed back to :meth:`write`).

        ``publishers``: the topic's ``TopicEndpointInfo`` when it was found (their QoS).
        """
        raise NotImplementedError

    def write(self, channel, data):
        """Take one serialized message of ``channel``'s topic."""
        raise NotImplementedError

    def _scan(self):
        if self._done:
            return
        for topic, types in self.node.get_topic_names_and_types():
            # An action's own topics (/swarm/fly_to/_action/feedback, .../status) are hidden,
            # left out as ros2 bag record leaves them; their types have no .msg to record with.
            if topic in self._channels or topic in self.skipped or len(types) != 1 or \
                    '/_action/' in topic:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            ros_type = types[0]
            try:
                msg_class = _message_class(ros_type)
                if ros_type not in self._definitions:
                    self._definitions[ros_type] = message_definition(ros_type)
            except (LookupError, OSError, ValueError, ImportError, AttributeError) as error:
                self._skip(topic, ros_type, error)   # SchemaError, or anything a type may raise
                continue
            channel = self.open_channel(topic, ros_type, self._definitions[ros_type],
                                        publishers)
            self._channels[topic] = channel
            self._subscriptions.append(self.node.create_subscription(
                msg_class, topic, lambda data, c=channel: self._take(c, data),
                _mirror_qos(publishers), raw=True))

    def _take(self, channel, data):
        if not self._done:
            self.write(channel, data)
            self.count += 1

    def _skip(self, topic, ros_type, error):
        self.skipped[topic] = ros_type
        if ros_type in self.unrecordable:
            return
        self.unrecordable[ros_type] = str(error)
        self.node.get_logger().warning(
            f'{self.label}: not taking {topic} nor any other {ros_type} topic: {error}')

    def _stop(self):
        """Take no more messages: drop the scan timer and the subscriptions."""
        self._done = True   # keeps the callbacks out, whatever follows
        subscriptions, timer = self._subscriptions, self._timer
        self._subscriptions, self._timer = [], None
        with contextlib.suppress(Exception):   # after Ctrl-C the context may be gone
            for subscription in subscriptions:
                self.node.destroy_subscription(subscription)
            if timer is not None:
                self.node.destroy_timer(timer)


class McapRecorder(GraphTap):
    """Records every topic that appears into the rosbag2 bag folder ``path``.

    The bag holds ``path/<name>_0.mcap`` and ``path/metadata.yaml`` (see :class:`GraphTap`).

    The bag is written as the folder ``.<name>.part`` beside ``path`` and renamed to ``path``
    once :meth:`close` finished it (the MCAP's summary section, then ``metadata.yaml``), so
    ``path`` is always a complete bag or absent. :meth:`close` finishes what was recorded
    whatever ended the run (the episode's end, Ctrl-C, an exception elsewhere): every message
    in it is whole. It deletes the partial folder instead when writing failed (a full disk:
    what is on disk may end inside a record), as :meth:`abort` does. A process killed outright
    leaves only the ``.part`` folder; a ``path`` left by an earlier run is deleted when
    recording starts. A topic whose type has no schema (see :func:`message_definition`) is
    logged once per type and not recorded.
    """

    def __init__(self, node, path, scan_period_s=0.5):
        from mcap.writer import CompressionType, Writer

        super().__init__(node, scan_period_s, label='recorder')
        self.path = Path(path)
        self.partial_path = self.path.with_name(f'.{self.path.name}.part')
        self.mcap_name = f'{self.path.name}_0.mcap'   # as rosbag2 names a bag's first file
        self._schemas = {}
        self._topics = {}      # channel id -> (topic, ros type, [QoS dict], type hash)
        self._counts = {}      # channel id -> messages written
        self._first_ns = self._last_ns = None
        self._failed = False   # a write to the file raised: it cannot be finished
        self.kept = False      # close() gave the finished bag its name
        shutil.rmtree(self.partial_path, ignore_errors=True)   # a killed run's
        self.partial_path.mkdir(parents=True)
        self._stream = open(self.partial_path / self.mcap_name, 'wb')
        try:
            _remove(self.path)   # an earlier run's: the folder holds this run's
            self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
            self._writing(self._writer.start, profile='ros2', library='swarm_sim recorder')
            self.start()
        except BaseException:
            self.abort()
            raise

    @property
    def mcap_path(self):
        """The bag's MCAP file once :meth:`close` finished it."""
        return self.path / self.mcap_name

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        self.close()

    def _writing(self, call, *args, **kwargs):
        """Call a method of the writer; a failure marks the file as one not to finish."""
        try:
            return call(*args, **kwargs)
        except BaseException:
            self._failed = True
            raise

    def open_channel(self, topic, ros_type, definition, publishers=()):
        """Register the topic's channel (and its type's schema, once) in the MCAP file."""
        if ros_type not in self._schemas:
            self._schemas[ros_type] = self._writing(
                self._writer.register_schema, name=ros_type, encoding='ros2msg',
                data=definition.encode())
        profiles = [qos_dict(p.qos_profile) for p in publishers]
        hashes = {str(h) for h in (getattr(p, 'topic_type_hash', None) for p in publishers)
                  if h is not None}
        type_hash = hashes.pop() if len(hashes) == 1 else ''
        channel = self._writing(
            self._writer.register_channel, topic=topic, message_encoding='cdr',
            schema_id=self._schemas[ros_type],
            metadata={'offered_qos_profiles': _yaml(profiles), 'topic_type_hash': type_hash})
        self._topics[channel] = (topic, ros_type, profiles, type_hash)
        self._counts[channel] = 0
        return channel

    def write(self, channel, data):
        """Write one message, stamped with the wall time it arrived."""
        now = time.time_ns()
        self._writing(self._writer.add_message, channel_id=channel, log_time=now,
                      publish_time=now, data=bytes(data), sequence=self.count)
        self._counts[channel] += 1
        if self._first_ns is None:
            self._first_ns = now
        self._last_ns = now

    def metadata(self):
        """Return the bag's ``metadata.yaml`` content (rosbag2's format, version 9)."""
        count = sum(self._counts.values())
        start = self._first_ns or 0
        duration = (self._last_ns - self._first_ns) if count else 0
        return {'rosbag2_bagfile_information': {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': ros_type,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': profiles,
                                    'type_description_hash': type_hash},
                 'message_count': self._counts[channel]}
                for channel, (topic, ros_type, profiles, type_hash) in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_name],
            'files': [{'path': self.mcap_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': {'recorded_by': 'swarm_sim recorder'},
            'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
        }}

    def close(self):
        """Finish the bag (the MCAP's summary section, then ``metadata.yaml``), name it ``path``.

        After a failed write, or should finishing fail, the partial folder is deleted instead
        (the latter raises); returns whether ``path`` holds the recording.
        """
        if self._done:
            return self.kept
        self._stop()
        if self._failed:
            self.node.get_logger().error(
                f'recorder: writing {self.partial_path} failed: deleted it, no recording')
            self._discard()
            return False
        try:
            self._writer.finish()
            self._stream.close()
            (self.partial_path / 'metadata.yaml').write_text(_yaml(self.metadata()))
            os.replace(self.partial_path, self.path)
        except BaseException:
            self._discard()
            raise
        self.kept = True
        return True

    def abort(self):
        """Stop recording and delete the partial folder; ``path`` is left as it was."""
        if not self._done:
            self._stop()
        self._discard()

    def _discard(self):
        try:
            self._stream.close()
        except OSError:
            pass
        shutil.rmtree(self.partial_path, ignore_errors=True)


def _remove(path):
    """Delete ``path``, a folder or a file, if it exists."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _yaml(data):
    import yaml

    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def _duration(duration):
    nanoseconds = int(duration.nanoseconds)
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def qos_dict(profile):
    """Return an rclpy ``QoSProfile`` as rosbag2 writes one in ``offered_qos_profiles`` (v9)."""
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _duration(profile.deadline),
        'lifespan': _duration(profile.lifespan),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def _message_class(ros_type):
    """Return the Python class of ``pkg/msg/Name``; raise :class:`SchemaError` if there is none."""
    try:
        package, kind, name = ros_type.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError) as error:
        raise SchemaError(f'no Python class for {ros_type}: {error}', ros_type) from None


def _mirror_qos(publishers):
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  for p in publishers)
    return QoSProfile(
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
