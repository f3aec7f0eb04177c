#!/usr/bin/env python3
"""Stand-in for the `ros2` command: `run`, `pkg`, `topic`, `node`, `param`, `service`, `action`.

ros2cli is not installable from the wheels this workspace uses, so `scripts/lib/env.sh` puts this
file into the venv as `ros2` when no real `ros2` exists. On a full ROS 2 install the real
``ros2`` takes its place and everything written for this one works unchanged.

- ``ros2 run`` and ``ros2 pkg`` resolve executables through the ament index exactly as ros2cli
  does (``<prefix of PKG>/lib/PKG/EXECUTABLE``); ``run`` replaces itself with the executable,
  passing every argument (``--ros-args`` included) through.
- ``ros2 topic list|info|echo|hz``, ``ros2 node list|info`` and ``ros2 param list|get|set`` are
  built on rclpy (and on rosidl_runtime_py where it is installed, with an equivalent of its
  ``message_to_yaml`` below where it is not) and print what ros2cli prints.
- ``ros2 topic pub``, ``ros2 service call`` and ``ros2 action send_goal [--feedback]`` take the
  message's values as YAML, as ros2cli does (``"{height: 0.5, duration: 2.0}"``), and print what
  ros2cli prints: the request, the response; the goal, its id, the feedback, the result and its
  status.

There is no daemon: each graph verb starts a hidden node of its own (``_ros2cli_standin_<pid>``)
and discovers the graph itself. The list verbs and ``topic info`` wait ``--spin-time`` (3 s):
measured here, a running participant often answered a newcomer only at its next periodic
announcement (every 3 s with Fast DDS), so a shorter wait misses nodes at random. ``node
info``, ``echo``, ``hz`` and the ``param`` verbs wait for the node or topic they name, and no
longer (``--spin-time`` / ``--timeout``). Options that ros2cli lacks are marked "(stand-in)" in
``--help``.

A failure is one ``error: ...`` line on stderr and exit status 1 (2 for bad arguments); Ctrl-C
or SIGTERM ends ``echo`` and ``hz`` quietly with status 0. rclpy is imported only inside the graph
verbs, so ``ros2 run`` stays fast.
"""

import argparse
import os
import shlex
import sys
import time


SPIN_TIME_S = 3.0      # discovery wait of the list verbs and topic info [s]
WAIT_S = 5.0           # longest wait for the topic (echo, hz) or node (param) a verb names [s]
SETTLE_S = 0.5         # what a verb waits for counts as found once unchanged this long [s]
TRUNCATE_LENGTH = 128  # ros2 topic echo's default --truncate-length
HZ_WINDOW = 10000      # ros2 topic hz's default --window

# The short keys of rclpy.qos (spelled out here so that building the parser imports no rclpy).
QOS_PROFILES = ('default', 'system_default', 'sensor_data', 'services_default', 'parameters',
                'parameter_events', 'action_status_default', 'best_available')
QOS_RELIABILITY = ('system_default', 'reliable', 'best_effort', 'best_available')
QOS_DURABILITY = ('system_default', 'transient_local', 'volatile', 'best_available')
QOS_HISTORY = ('system_default', 'keep_last', 'keep_all')

#: rcl_interfaces/msg/ParameterType -> (name, `ros2 param get` label, ParameterValue field).
PARAMETER_TYPES = {
    0: ('not set', 'Parameter not set.', None),
    1: ('boolean', 'Boolean value is:', 'bool_value'),
    2: ('integer', 'Integer value is:', 'integer_value'),
    3: ('double', 'Double value is:', 'double_value'),
    4: ('string', 'String value is:', 'string_value'),
    5: ('byte array', 'Byte values are:', 'byte_array_value'),
    6: ('boolean array', 'Boolean values are:', 'bool_array_value'),
    7: ('integer array', 'Integer values are:', 'integer_array_value'),
    8: ('double array', 'Double values are:', 'double_array_value'),
    9: ('string array', 'String values are:', 'string_array_value'),
}


class CliError(Exception):
    """A failure the user can act on: printed as one ``error:`` line, exit status 1."""


def _fail(message):
    print(f'error: {message}', file=sys.stderr)
    return 1


def _package_prefix(package):
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        return get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        return None


def _executables(prefix, package):
    lib_dir = os.path.join(prefix, 'lib', package)
    if not os.path.isdir(lib_dir):
        return []
    return sorted(
        name for name in os.listdir(lib_dir)
        if os.path.isfile(os.path.join(lib_dir, name))
        and os.access(os.path.join(lib_dir, name), os.X_OK)
    )


def _all_packages():
    from ament_index_python.packages import get_packages_with_prefixes

    return get_packages_with_prefixes()


def _no_index_hint():
    if not os.environ.get('AMENT_PREFIX_PATH'):
        return ' (AMENT_PREFIX_PATH is empty: source install/setup.bash first)'
    return ' (is the workspace built and install/setup.bash sourced?)'


def cmd_run(args):
    """Replace this process with PACKAGE's EXECUTABLE, as `ros2 run` does."""
    prefix = _package_prefix(args.package)
    if prefix is None:
        return _fail(f"package '{args.package}' not found{_no_index_hint()}")
    executables = _executables(prefix, args.package)
    if args.executable not in executables:
        choices = ', '.join(executables) or 'none'
        return _fail(f"no executable '{args.executable}' in package '{args.package}' "
                     f'(it has: {choices})')
    path = os.path.join(prefix, 'lib', args.package, args.executable)
    argv = [path, *args.argv]
    if args.prefix:
        argv = [*shlex.split(args.prefix), *argv]
    try:
        os.execvp(argv[0], argv)
    except OSError as error:
        return _fail(f'cannot start {argv[0]}: {error.strerror}')


def cmd_pkg(args):
    """List packages, a package's prefix, or executables."""
    if args.pkg_command == 'list':
        for name in sorted(_all_packages()):
            print(name)
        return 0
    if args.pkg_command == 'prefix':
        prefix = _package_prefix(args.package)
        if prefix is None:
            return _fail(f"package '{args.package}' not found{_no_index_hint()}")
        print(prefix)
        return 0
    packages = [args.package] if args.package else sorted(_all_packages())
    for package in packages:
        prefix = _package_prefix(package)
        if prefix is None:
            return _fail(f"package '{package}' not found{_no_index_hint()}")
        for executable in _executables(prefix, package):
            print(f'{package} {executable}')
    return 0


# --- the graph verbs' node ------------------------------------------------------------------


class Session:
    """An rclpy context and one hidden node for a graph verb; Ctrl-C and SIGTERM set ``stopped``.

    rclpy's own signal handlers are off: a signal ends the verb's loop between callbacks instead
    of raising KeyboardInterrupt inside one. The node logs nothing to /rosout and offers no
    parameter or type description services, so it leaves the counts of the graph as they are.
    """

    def __init__(self):
        import signal

        try:
            import rclpy
        except ImportError:
            raise CliError(f'rclpy cannot be imported{_no_index_hint()}') from None
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self.stopped = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._stop)
        self._rclpy = rclpy
        rclpy.init(args=['ros2'], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            f'_ros2cli_standin_{os.getpid()}', enable_rosout=False,
            start_parameter_services=False,
            parameter_overrides=[Parameter('start_type_description_service', value=False)])
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _stop(self, signum, frame):
        self.stopped = True

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def spin_once(self, timeout_s=0.05):
        """Run at most one callback, waiting at most ``timeout_s`` for one."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def _check_stopped(self):
        if self.stopped:
            raise KeyboardInterrupt

    def spin_until(self, done, timeout_s):
        """Spin until ``done()`` is true or ``timeout_s`` ran out; return ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.spin_once(min(0.05, max(0.0, deadline - time.monotonic())))
            self._check_stopped()
        return done()

    def spin_for(self, seconds):
        """Spin for ``seconds`` (how the list verbs discover the graph)."""
        self.spin_until(lambda: False, seconds)

    def settle(self, snapshot, ready, timeout_s):
        """Spin until ``ready(snapshot())`` holds and has not changed for SETTLE_S; return it.

        Returns the latest snapshot, ready or not, after ``timeout_s`` at most.
        """
        deadline = time.monotonic() + timeout_s
        last, since = snapshot(), time.monotonic()
        while True:
            now = time.monotonic()
            if now >= deadline or (now - since >= SETTLE_S and ready(last)):
                return last
            self.spin_once(min(0.05, deadline - now))
            self._check_stopped()
            current = snapshot()
            if current != last:
                last, since = current, time.monotonic()

    def topics(self):
        """Return the topics of the graph as sorted (name, types) pairs."""
        return _sorted_pairs(self.node.get_topic_names_and_types())

    def node_names(self, include_hidden=False):
        """Return the full names of the nodes in the graph (hidden ones only if asked)."""
        return [_full_name(name, namespace)
                for name, namespace in self.node.get_node_names_and_namespaces()
                if include_hidden or not _is_hidden(name)]

    def topic_types(self, topic):
        """Return the types of ``topic`` in the graph (empty while it is not there)."""
        return next((tuple(types) for name, types in self.node.get_topic_names_and_types()
                     if name == topic), ())


def _sorted_pairs(names_and_types):
    return tuple(sorted((name, tuple(types)) for name, types in names_and_types))


def _full_name(name, namespace):
    return f'{namespace.rstrip("/")}/{name}'


def _split_name(full_name):
    """Return (name, namespace) of a full node name."""
    namespace, _, name = full_name.rpartition('/')
    return name, namespace or '/'


def _is_hidden(name):
    """Whether a node, topic or service name is hidden (a part of it starts with '_')."""
    return any(part.startswith('_') for part in name.split('/'))


def _short(error):
    """One line of an rcl/rclpy error message, without its source location."""
    line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return line.split(', at /')[0].rstrip(':')


def _topic_name(name):
    """Return ``name`` as a fully qualified topic name; CliError if it is not a valid one."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        full_name = expand_topic_name(name, 'ros2', '/')
        validate_full_topic_name(full_name)
    except (InvalidTopicNameException, ValueError) as error:
        reason = _short(error).removeprefix(f"topic name '{name}' is invalid: ")
        raise CliError(f"invalid topic name '{name}': {reason}") from None
    return full_name


def _node_name(name):
    """Return ``name`` with its leading slash, as ros2cli takes node names."""
    return name if name.startswith('/') else f'/{name}'


# --- messages ---------------------------------------------------------------------------------


def _import_message(type_name):
    """Return the class of message ``PACKAGE/msg/NAME`` (``rosidl_runtime_py``'s get_message)."""
    import importlib

    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise ValueError(type_name)
    return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])


def message_class(type_name):
    """Return the class of message type ``type_name``; CliError if it cannot be imported."""
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        get_message = _import_message
    try:
        cls = get_message(type_name)
    except (AttributeError, ImportError, ValueError):
        raise CliError(f"unknown message type '{type_name}' (expected PACKAGE/msg/NAME of a "
                       'built and sourced package)') from None
    if not hasattr(cls, 'SLOT_TYPES'):
        raise CliError(f"'{type_name}' is not a message type")
    return cls


def _is_message(value):
    return hasattr(value, 'get_fields_and_field_types')


def field_path(cls, field):
    """Return the names of ``--field a.b.c``, checked against message class ``cls``."""
    names = [name for name in field.split('.') if name]
    if not names:
        raise CliError(f"invalid --field '{field}': give field names joined by '.'")
    value = cls()
    for name in names:
        if not _is_message(value):
            raise CliError(f"invalid --field '{field}': '{name}' is below a field that is not "
                           'a message')
        if name not in value.get_fields_and_field_types():
            fields = ', '.join(value.get_fields_and_field_types())
            raise CliError(f"invalid --field '{field}': {type(value).__name__} has no field "
                           f"'{name}' (it has: {fields})")
        value = getattr(value, name)
    return names


def message_to_yaml(msg, truncate_length=None, no_arr=False, no_str=False, flow_style=False):
    """Return message ``msg`` as YAML, as ``rosidl_runtime_py.message_to_yaml`` does.

    That function is used where rosidl_runtime_py is installed (a full ROS 2 install); the
    wheels of this workspace lack it, and :func:`_plain` follows its rules to the same text.
    """
    try:
        from rosidl_runtime_py import message_to_yaml as rosidl_message_to_yaml
    except ImportError:
        rosidl_message_to_yaml = None
    options = {'truncate_length': truncate_length, 'no_arr': no_arr, 'no_str': no_str}
    if rosidl_message_to_yaml is not None:
        return rosidl_message_to_yaml(msg, flow_style=flow_style, **options)
    import yaml

    return yaml.dump(_plain(msg, None, options), allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style, sort_keys=False)


def _plain(value, slot_type, options):
    """Return a message or field value as plain Python data (dicts in field order, lists)."""
    import array

    import numpy

    limit = options['truncate_length']
    if isinstance(value, bytes):
        value = ''.join(chr(byte) for byte in value)
        return value[:limit] + '...' if limit is not None and len(value) > limit else value
    if isinstance(value, str):
        if options['no_str']:
            return f'<string length: <{len(value)}>>'
        return value[:limit] + '...' if limit is not None and len(value) > limit else value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        if options['no_arr'] and slot_type is not None:
            return _array_summary(value, slot_type)
        items = [_plain(item, None, options) for item in value[:limit]]
        return items + ['...'] if limit is not None and len(value) > limit else items
    if isinstance(value, numpy.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    fields = value.get_fields_and_field_types()
    return {name: _plain(getattr(value, name), field_type, options)
            for name, field_type in zip(fields, value.SLOT_TYPES, strict=True)}


def _array_summary(value, slot_type):
    """Return the ``--no-arr`` text of an array field: its type and length."""
    from rosidl_parser import definition

    element = slot_type.value_type
    if isinstance(element, definition.BasicType):
        element_name = element.typename
    elif isinstance(element, definition.AbstractWString):
        element_name = 'wstring'
    elif isinstance(element, definition.AbstractString):
        element_name = 'string'
    elif isinstance(element, definition.NamespacedType):
        element_name = '/'.join(element.namespaced_name())
    else:
        element_name = getattr(element, 'name', 'unknown')
    if isinstance(slot_type, definition.Array):
        return f'<array type: {element_name}[{slot_type.size}]>'
    if isinstance(slot_type, definition.BoundedSequence):
        return (f'<sequence type: {element_name}[{slot_type.maximum_size}], '
                f'length: {len(value)}>')
    return f'<sequence type: {element_name}, length: {len(value)}>'


# --- ros2 topic -------------------------------------------------------------------------------


def cmd_topic_list(args):
    """Print the topics of the graph, as `ros2 topic list` does."""
    with Session() as session:
        session.spin_for(args.spin_time)
        topics = [(name, types) for name, types in session.topics()
                  if args.include_hidden_topics or not _is_hidden(name)]
        counts = {name: (session.node.count_publishers(name),
                         session.node.count_subscribers(name)) for name, _ in topics}
    if args.count_topics:
        print(len(topics))
    elif args.verbose:
        for index, label in enumerate(('publisher', 'subscriber')):
            print('Published topics:' if index == 0 else 'Subscribed topics:')
            for name, types in topics:
                count = counts[name][index]
                if count:
                    plural = 's' if count > 1 else ''
                    print(f' * {name} [{", ".join(types)}] {count} {label}{plural}')
            print()
    else:
        for name, types in topics:
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def cmd_topic_info(args):
    """Print a topic's type and endpoint counts (and endpoints), as `ros2 topic info` does."""
    with Session() as session:
        topic = _topic_name(args.topic_name)
        session.spin_for(args.spin_time)
        types = session.topic_types(topic)
        if not types:
            raise CliError(f"unknown topic '{topic}' (not in the graph after "
                           f'{args.spin_time:g} s; see --spin-time)')
        publishers = session.node.get_publishers_info_by_topic(topic)
        subscriptions = session.node.get_subscriptions_info_by_topic(topic)
    end = '\n\n' if args.verbose else '\n'
    print(f'Type: {types[0] if len(types) == 1 else list(types)}', end=end)
    for label, infos in (('Publisher', publishers), ('Subscription', subscriptions)):
        print(f'{label} count: {len(infos)}', end=end)
        if args.verbose:
            for info in infos:
                print(info, end=end)
    return 0


def _echo_qos(args, publishers, note=True):
    """Return the QoS of `ros2 topic echo`: ros2cli's choice, then the --qos-* options.

    From the --qos-profile preset (sensor_data), reliability and durability follow the
    publishers found: reliable only if all of them are, transient local only if all of them
    are, so best-effort topics and latched ones both work (with a ``note`` on stderr when only
    some are). A --qos-* option wins over both.
    """
    from rclpy.qos import (
        QoSDurabilityPolicy,
        QoSHistoryPolicy,
        QoSPresetProfiles,
        QoSProfile,
        QoSReliabilityPolicy,
    )

    preset = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    profile = QoSProfile(history=preset.history, depth=preset.depth,
                         reliability=preset.reliability, durability=preset.durability,
                         liveliness=preset.liveliness)
    if publishers:
        profile.reliability = _common_policy(
            publishers, 'reliability', QoSReliabilityPolicy.RELIABLE,
            QoSReliabilityPolicy.BEST_EFFORT, note and args.qos_reliability is None)
        profile.durability = _common_policy(
            publishers, 'durability', QoSDurabilityPolicy.TRANSIENT_LOCAL,
            QoSDurabilityPolicy.VOLATILE, note and args.qos_durability is None)
    if args.qos_reliability:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_durability:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_history:
        profile.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_depth is not None and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def _common_policy(publishers, policy, strict, relaxed, warn):
    """Return ``strict`` if every publisher offers it, else ``relaxed`` (noted if some do)."""
    offering = sum(getattr(info.qos_profile, policy) == strict for info in publishers)
    if offering == len(publishers):
        return strict
    if offering and warn:
        kind = type(strict).__name__
        print(f'Some, but not all, publishers are offering {kind}.{strict.name}. Falling back '
              f'to {kind}.{relaxed.name} as it will connect to all publishers', file=sys.stderr)
    return relaxed


def _echo_text(value, args):
    """Return what `ros2 topic echo` prints of one message (or --field of it), '---' aside."""
    limit = None if args.full_length else args.truncate_length
    if _is_message(value):
        return message_to_yaml(value, truncate_length=limit, no_arr=args.no_arr,
                               no_str=args.no_str, flow_style=args.flow_style)
    plain = _plain(value, None, {'truncate_length': limit, 'no_arr': False,
                                 'no_str': args.no_str})
    return f'{plain}\n'


def _subscribed_class(session, topic, spin_time):
    """Return the message class of ``topic`` in the graph (CliError if not one known)."""
    types = session.topic_types(topic)
    if not types:
        raise CliError(f"topic '{topic}' not found within {spin_time:g} s (is it published, in "
                       'this ROS_DOMAIN_ID? see --spin-time)')
    if len(types) > 1:
        raise CliError(f"topic '{topic}' has more than one type ({', '.join(types)}): give the "
                       'one to use')
    return message_class(types[0])


class Echo:
    """The subscription of `ros2 topic echo`, printing each message as a YAML document.

    Until the first message arrives it follows the publishers that discovery finds, subscribing
    again when they call for another QoS (a latched publisher found late, say).
    """

    def __init__(self, session, topic, cls, args):
        self.session, self.topic, self.cls, self.args = session, topic, cls, args
        self.names = field_path(cls, args.field) if args.field is not None else []
        self.printed = 0
        self.subscription = None
        self.qos = None

    def follow_publishers(self):
        """Subscribe, or subscribe again if the publishers now call for another QoS."""
        qos = _echo_qos(self.args, self.session.node.get_publishers_info_by_topic(self.topic),
                        note=self.subscription is None)
        if self.subscription is not None and (self.printed or qos == self.qos):
            return
        if self.subscription is not None:
            self.session.node.destroy_subscription(self.subscription)
        self.qos = qos
        self.subscription = self.session.node.create_subscription(
            self.cls, self.topic, self._on_message, qos)

    def _on_message(self, msg):
        if self.args.once and self.printed:
            return
        for name in self.names:
            msg = getattr(msg, name)
        sys.stdout.write(_echo_text(msg, self.args) + '---\n')
        sys.stdout.flush()
        self.printed += 1

    def done(self):
        """Whether --once has its message."""
        return bool(self.args.once and self.printed)


def cmd_topic_echo(args):
    """Print the messages of a topic as YAML documents, as `ros2 topic echo` does."""
    cls = message_class(args.message_type) if args.message_type else None
    with Session() as session:
        topic = _topic_name(args.topic_name)
        if session.spin_until(lambda: session.node.get_publishers_info_by_topic(topic),
                              args.spin_time):
            # a moment more for other publishers, whose QoS the subscription follows too
            session.spin_for(SETTLE_S)
        echo = Echo(session, topic, cls or _subscribed_class(session, topic, args.spin_time),
                    args)
        echo.follow_publishers()
        deadline = time.monotonic() + (args.timeout if args.timeout else float('inf'))
        followed = time.monotonic()
        while not session.stopped and not echo.done() and time.monotonic() < deadline:
            session.spin_once(0.1)
            if not echo.printed and time.monotonic() - followed > SETTLE_S:
                echo.follow_publishers()
                followed = time.monotonic()
    if args.once and not echo.printed and not session.stopped:
        raise CliError(f'no message on {topic} within {args.timeout:g} s (see --timeout and '
                       'the --qos-* options)')
    return 0


class RateMeter:
    """The statistics of `ros2 topic hz` over the intervals between message arrivals."""

    def __init__(self, window):
        from collections import deque

        self.intervals = deque(maxlen=window)
        self.count = 0
        self.last_ns = None      # arrival of the newest message
        self.printed_ns = None   # arrival of the newest message in the last report

    def add(self, now_ns):
        """Count one message arrived at ``now_ns`` (monotonic clock)."""
        if self.last_ns is not None:
            self.intervals.append(now_ns - self.last_ns)
        self.last_ns = now_ns
        self.count += 1

    def due(self):
        """Whether a report is due: one second of arrivals after the previous one (ros2cli)."""
        if not self.intervals:
            return False
        if self.printed_ns is None:
            self.printed_ns = self.last_ns
            return False
        return self.last_ns >= self.printed_ns + 1_000_000_000

    def unreported(self):
        """Whether messages arrived since the last report (and a rate can be given)."""
        return bool(self.intervals) and self.last_ns != self.printed_ns

    def report(self):
        """Return the report text of ros2cli, and take it as printed."""
        intervals = self.intervals
        mean = sum(intervals) / len(intervals)
        std_dev = (sum((x - mean) ** 2 for x in intervals) / len(intervals)) ** 0.5
        self.printed_ns = self.last_ns
        return (f'average rate: {1e9 / mean if mean > 0 else 0.0:.3f}\n'
                f'\tmin: {min(intervals) * 1e-9:.3f}s max: {max(intervals) * 1e-9:.3f}s '
                f'std dev: {std_dev * 1e-9:.5f}s window: {len(intervals)}')


def cmd_topic_hz(args):
    """Print the rate of a topic once a second, as `ros2 topic hz` does."""
    from rclpy.qos import qos_profile_sensor_data

    with Session() as session:
        topic = _topic_name(args.topic_name)
        session.spin_until(lambda: session.topic_types(topic), args.spin_time)
        cls = _subscribed_class(session, topic, args.spin_time)
        meter = RateMeter(args.window)
        # raw: only the arrival times count, so the messages are not deserialised
        session.node.create_subscription(cls, topic, lambda _: meter.add(time.monotonic_ns()),
                                         qos_profile_sensor_data, raw=True)
        end = time.monotonic() + args.duration if args.duration else float('inf')
        while not session.stopped and time.monotonic() < end:
            session.spin_once(min(0.1, max(0.0, end - time.monotonic())))
            if meter.due():
                print(meter.report(), flush=True)
    if meter.unreported():
        print(meter.report(), flush=True)
    if args.duration and not session.stopped and meter.count < 2:
        raise CliError(f'{meter.count} message(s) on {topic} in {args.duration:g} s: too few '
                       'for a rate')
    return 0


# --- ros2 node --------------------------------------------------------------------------------


def cmd_node_list(args):
    """Print the nodes of the graph, as `ros2 node list` does."""
    with Session() as session:
        session.spin_for(args.spin_time)
        names = sorted(session.node_names(include_hidden=args.all))
    if args.count_nodes:
        print(len(names))
        return 0
    if len(set(names)) < len(names):
        print('WARNING: Be aware that there are nodes in the graph that share an exact name, '
              'which can have unintended side effects.', file=sys.stderr)
    for name in names:
        print(name)
    return 0


def _node_interfaces(session, full_name, include_hidden):
    """Return the node's interfaces by section of `ros2 node info`; None if it is not there."""
    from rclpy.action.graph import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )
    from rclpy.node import NodeNameNonExistentError

    node = session.node
    name, namespace = _split_name(full_name)
    queries = (('Subscribers', node.get_subscriber_names_and_types_by_node),
               ('Publishers', node.get_publisher_names_and_types_by_node),
               ('Service Servers', node.get_service_names_and_types_by_node),
               ('Service Clients', node.get_client_names_and_types_by_node),
               ('Action Servers', lambda *n: get_action_server_names_and_types_by_node(node, *n)),
               ('Action Clients', lambda *n: get_action_client_names_and_types_by_node(node, *n)))
    if full_name not in session.node_names(include_hidden=True):
        return None
    try:
        return tuple((section, tuple((topic, tuple(types))
                                     for topic, types in sorted(query(name, namespace))
                                     if include_hidden or not _is_hidden(topic)))
                     for section, query in queries)
    except NodeNameNonExistentError:
        return None


def cmd_node_info(args):
    """Print a node's topics, services and actions, as `ros2 node info` does."""
    full_name = _node_name(args.node_name)
    with Session() as session:
        # A node's interfaces come with its participant's discovery, all in a burst.
        sections = session.settle(
            lambda: _node_interfaces(session, full_name, args.include_hidden),
            lambda snapshot: snapshot is not None, args.spin_time)
        count = session.node_names(include_hidden=True).count(full_name)
    if sections is None:
        raise CliError(f"unable to find node '{full_name}' within {args.spin_time:g} s (is it "
                       'running, in this ROS_DOMAIN_ID? see --spin-time)')
    if count > 1:
        print(f'There are {count} nodes in the graph with the exact name "{full_name}". You are '
              'seeing information about only one of them.', file=sys.stderr)
    print(full_name)
    for section, interfaces in sections:
        print(f'  {section}:')
        # an empty section is an empty line, as in ros2cli
        print('\n'.join(f'    {name}: {", ".join(types)}' for name, types in interfaces))
    return 0


# --- ros2 param -------------------------------------------------------------------------------


def _parameter_client(session, full_name, timeout_s):
    """Return a parameter client of node ``full_name`` once the node and its services are up."""
    from rclpy.parameter_client import AsyncParameterClient

    deadline = time.monotonic() + timeout_s
    if not session.spin_until(lambda: full_name in session.node_names(include_hidden=True),
                              timeout_s):
        raise CliError(f"node '{full_name}' not found within {timeout_s:g} s (is it running, in "
                       'this ROS_DOMAIN_ID? see --timeout)')
    client = AsyncParameterClient(session.node, full_name)
    if not session.spin_until(client.services_are_ready,
                              max(1.0, deadline - time.monotonic())):
        raise CliError(f'node {full_name} offers no parameter services (none found within '
                       f'{timeout_s:g} s)')
    return client


def _result(session, future, timeout_s, what):
    """Return the response of a service call once it came; CliError if it did not."""
    if not session.spin_until(future.done, timeout_s):
        raise CliError(f'{what} got no answer within {timeout_s:g} s')
    if future.exception() is not None:
        raise CliError(f'{what} failed: {_short(future.exception())}')
    return future.result()


def _filter_pattern(expression):
    """Return the compiled ``--filter`` regular expression (None without one)."""
    import re

    if expression is None:
        return None
    try:
        return re.compile(expression)
    except re.error as error:
        raise CliError(f"invalid --filter '{expression}': {error}") from None


def _parameter_clients(session, args):
    """Return {full name: parameter client} of the nodes `ros2 param list` asks.

    The node named must answer; of all nodes, those without parameter services within
    ``--timeout`` are noted on stderr and left out, as ros2cli does.
    """
    from rclpy.parameter_client import AsyncParameterClient

    if args.node_name:
        full_name = _node_name(args.node_name)
        return {full_name: _parameter_client(session, full_name, args.timeout)}
    session.spin_for(args.spin_time)
    own = session.node.get_fully_qualified_name()
    clients = {name: AsyncParameterClient(session.node, name)
               for name in sorted(set(session.node_names(args.include_hidden_nodes)))
               if name != own}
    session.spin_until(lambda: all(c.services_are_ready() for c in clients.values()),
                       args.timeout)
    for name, client in list(clients.items()):
        if not client.services_are_ready():
            print(f'Wait for service timed out waiting for parameter services for node {name}',
                  file=sys.stderr)
            del clients[name]
    return clients


def _parameter_types(session, client, names, timeout_s):
    """Return {parameter name: type name} of ``names`` on the client's node."""
    described = _result(session, client.describe_parameters(names), timeout_s,
                        f'describe_parameters of {client.remote_node_name}')
    return {d.name: PARAMETER_TYPES.get(d.type, ('unknown',))[0] for d in described.descriptors}


def cmd_param_list(args):
    """Print the parameter names of one node or of every node, as `ros2 param list` does."""
    pattern = _filter_pattern(args.filter)
    listing = {}
    with Session() as session:
        clients = _parameter_clients(session, args)
        futures = {name: client.list_parameters(prefixes=args.param_prefixes)
                   for name, client in clients.items()}
        session.spin_until(lambda: all(f.done() for f in futures.values()), args.timeout)
        for full_name, future in futures.items():
            response = _result(session, future, 0.0, f'list_parameters of {full_name}')
            names = sorted(name for name in response.result.names
                           if pattern is None or pattern.match(name))
            if args.param_type and names:
                types = _parameter_types(session, clients[full_name], names, args.timeout)
                names = [f'{name} (type: {types.get(name, "unknown")})' for name in names]
            listing[full_name] = names
    for full_name, lines in listing.items():
        if not args.node_name and lines:
            print(f'{full_name}:')
        for line in lines:
            print(f'  {line}')
    return 0


def _python_value(parameter_value):
    """Return (label, value) of a ParameterValue as `ros2 param get` prints them."""
    _, label, field = PARAMETER_TYPES.get(parameter_value.type, (None, None, None))
    if label is None:
        raise CliError(f'unknown parameter type {parameter_value.type}')
    if field is None:
        return label, None
    value = getattr(parameter_value, field)
    return label, value if isinstance(value, (bool, int, float, str)) else list(value)


def cmd_param_get(args):
    """Print the type and value of a parameter, as `ros2 param get` does."""
    full_name = _node_name(args.node_name)
    with Session() as session:
        client = _parameter_client(session, full_name, args.timeout)
        response = _result(session, client.get_parameters([args.parameter_name]), args.timeout,
                           f'get_parameters of {full_name}')
    if not response.values:
        raise CliError(f"parameter '{args.parameter_name}' is not set on node {full_name} "
                       f'(see ros2 param list {full_name})')
    label, value = _python_value(response.values[0])
    if args.hide_type:
        print(value)
    else:
        print(label if value is None else f'{label} {value}')
    return 0


def cmd_param_set(args):
    """Set a parameter from a YAML-typed value, as `ros2 param set` does."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    full_name = _node_name(args.node_name)
    parameter = Parameter(name=args.parameter_name,
                          value=get_parameter_value(string_value=args.value))
    with Session() as session:
        client = _parameter_client(session, full_name, args.timeout)
        response = _result(session, client.set_parameters([parameter]), args.timeout,
                           f'set_parameters of {full_name}')
    result = response.results[0]
    reason = f': {result.reason}' if result.reason else ''
    if not result.successful:
        print(f'Setting parameter failed{reason}', file=sys.stderr)
        return 1
    print(f'Set parameter successful{reason}')
    return 0


# --- command line -----------------------------------------------------------------------------


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f'{text} is not positive')
    return value


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f'{text} is not positive')
    return value


def _add_spin_time(parser, what, default=WAIT_S):
    """Add the --spin-time of a verb that waits for ``what`` to appear."""
    parser.add_argument(
        '--spin-time', type=_positive_float, default=default, metavar='S',
        help=f'wait at most S seconds for {what} (default: %(default)s)')


def _add_graph_spin_time(parser, what):
    """Add the --spin-time of a verb that reports what discovery found of ``what``."""
    parser.add_argument(
        '--spin-time', type=_positive_float, default=SPIN_TIME_S, metavar='S',
        help=f'wait S seconds for the discovery of {what} (default: %(default)s). There is no '
             'daemon: each call discovers the graph itself, and a running participant may '
             'answer only at its next announcement (every 3 s with Fast DDS)')


def _verb(verbs, name, func, summary, description, epilog=None):
    parser = verbs.add_parser(name, help=summary, description=description, epilog=epilog,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.set_defaults(func=func)
    return parser


def _add_topic_parser(verbs):
    topic = verbs.add_parser('topic', help='list, inspect, echo and time topics',
                             description='Various topic related sub-commands.')
    topic_verbs = topic.add_subparsers(dest='topic_command', metavar='COMMAND', required=True)

    listing = _verb(topic_verbs, 'list', cmd_topic_list, 'list the topics of the graph',
                    'Output a list of available topics.')
    listing.add_argument('-t', '--show-types', action='store_true',
                         help='additionally show the topic type')
    listing.add_argument('-c', '--count-topics', action='store_true',
                         help='only display the number of topics discovered')
    listing.add_argument('--include-hidden-topics', action='store_true',
                         help='consider hidden topics as well')
    listing.add_argument('-v', '--verbose', action='store_true',
                         help='list full details about each topic (publisher and subscriber '
                              'counts)')
    _add_graph_spin_time(listing, 'the graph')

    info = _verb(topic_verbs, 'info', cmd_topic_info, 'print the type and endpoints of a topic',
                 'Print information about a topic: its type, and its publisher and '
                 'subscription counts.')
    info.add_argument('topic_name', help="name of the ROS topic (e.g. '/swarm/states')")
    info.add_argument('-v', '--verbose', action='store_true',
                      help='print each publisher and subscription too: node name and '
                           'namespace, topic type and type hash, GID and QoS profile')
    _add_graph_spin_time(info, 'the topic and its endpoints')

    echo = _verb(
        topic_verbs, 'echo', cmd_topic_echo, 'print the messages of a topic',
        'Output messages from a topic, each as a YAML document followed by a line "---".',
        epilog='QoS: from --qos-profile, the reliability and the durability follow the '
               'publishers\nfound, as in ros2cli: reliable if all of them are, transient local '
               'if all of\nthem are (so a latched topic gives its last message at once); a '
               '--qos-* option\nwins over that policy alone (ros2cli then drops both).\n\n'
               'examples:\n  ros2 topic echo /swarm/world --once --field goal\n'
               '  ros2 topic echo /drone0/observed_states --no-arr')
    echo.add_argument('topic_name', help="name of the ROS topic to listen to (e.g. '/chatter')")
    echo.add_argument('message_type', nargs='?',
                      help="type of the ROS message (e.g. 'std_msgs/msg/String'); default: "
                           "the topic's type in the graph")
    echo.add_argument('--qos-profile', choices=QOS_PROFILES, default='sensor_data',
                      help='quality of service preset profile to subscribe with (default: '
                           '%(default)s)')
    echo.add_argument('--qos-depth', metavar='N', type=int,
                      help='queue size to subscribe with (overrides the profile)')
    echo.add_argument('--qos-history', choices=QOS_HISTORY,
                      help='history of samples to subscribe with (overrides the profile)')
    echo.add_argument('--qos-reliability', choices=QOS_RELIABILITY,
                      help='reliability to subscribe with (default: compatible with the '
                           'publishers found)')
    echo.add_argument('--qos-durability', choices=QOS_DURABILITY,
                      help='durability to subscribe with (default: compatible with the '
                           'publishers found)')
    echo.add_argument('--field', metavar='FIELD',
                      help="echo a selected field of a message; '.' selects sub-fields (e.g. "
                           "'pose.pose.position')")
    echo.add_argument('-f', '--full-length', action='store_true',
                      help='output all elements of arrays, bytes and strings, not the first '
                           '--truncate-length and "..."')
    echo.add_argument('-l', '--truncate-length', type=int, default=TRUNCATE_LENGTH, metavar='N',
                      help='length to truncate arrays, bytes and strings to (default: '
                           '%(default)s)')
    echo.add_argument('--no-arr', action='store_true',
                      help="don't print array fields of messages, only their type and length")
    echo.add_argument('--no-str', action='store_true',
                      help="don't print string fields of messages, only their length")
    echo.add_argument('--flow-style', action='store_true',
                      help='print collections in the YAML flow style')
    echo.add_argument('--once', action='store_true',
                      help='print the first message received and exit (with --timeout: exit '
                           'status 1 if none came, stand-in)')
    echo.add_argument('--timeout', type=_positive_float, metavar='S',
                      help='stop after S seconds of listening')
    _add_spin_time(echo, 'a publisher of the topic to appear before subscribing')

    hz = _verb(topic_verbs, 'hz', cmd_topic_hz, 'print the publishing rate of a topic',
               'Print the average receiving rate of a topic once a second, with the minimum, '
               'maximum and\nstandard deviation of the intervals between messages (measured on '
               'the wall clock).',
               epilog='example (stand-in): ros2 topic hz /swarm/states --duration 5')
    hz.add_argument('topic_name', help="name of the ROS topic to listen to (e.g. '/chatter')")
    hz.add_argument('-w', '--window', type=_positive_int, default=HZ_WINDOW, metavar='WINDOW',
                    help='window size, in number of messages, for calculating the rate '
                         '(default: %(default)s)')
    hz.add_argument('--duration', type=_positive_float, metavar='S',
                    help='(stand-in) stop after S seconds of listening, with a last report '
                         'if messages came since the previous one; exit status 1 if fewer than '
                         '2 came')
    _add_spin_time(hz, 'the topic to appear before subscribing')

    pub = _verb(topic_verbs, 'pub', cmd_topic_pub, 'publish a message on a topic',
                'Publish a message (its values as YAML) at --rate until Ctrl-C, or --once, or '
                '--times N.',
                epilog="example: ros2 topic pub --once /swarm/goal geometry_msgs/msg/PointStamped "
                       "'{header: {frame_id: world}, point: {x: 2.0, y: 1.0}}'")
    pub.add_argument('topic_name', help="name of the ROS topic to publish to (e.g. '/chatter')")
    pub.add_argument('message_type', help="type of the ROS message (e.g. 'std_msgs/msg/String')")
    pub.add_argument('values', nargs='?', default='{}', help='values of the message as YAML')
    pub.add_argument('-r', '--rate', type=_positive_float, default=1.0, metavar='N',
                     help='publishing rate in Hz (default: %(default)s)')
    pub.add_argument('-1', '--once', action='store_true', help='publish one message and exit')
    pub.add_argument('-t', '--times', type=_positive_int, default=None, metavar='N',
                     help='publish N messages and exit')
    pub.add_argument('--qos-depth', type=_positive_int, default=10, metavar='N',
                     help='queue size of the (reliable, volatile) publisher (default: '
                          '%(default)s)')
    _add_spin_time(pub, 'a subscriber to match before the first message (--once, --times)')


def _fill(msg, values, where):
    """Set the fields of message ``msg`` from the YAML mapping ``values`` (ros2cli's rules)."""
    if values is None:
        return msg
    if not isinstance(values, dict):
        raise CliError(f'{where}: the values must be a YAML mapping such as "{{x: 1.0}}", got '
                       f'{values!r}')
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise CliError(f"{where}: {type(msg).__name__} has no field '{name}' (it has: "
                           f"{', '.join(fields)})")
        current = getattr(msg, name)
        try:
            if _is_message(current):
                _fill(current, value, f'{where}.{name}')
            else:
                setattr(msg, name, type(current)(value) if isinstance(current, (int, float, str))
                        and not isinstance(current, bool) else value)
        except (TypeError, ValueError, AssertionError) as error:
            raise CliError(f'{where}.{name}: cannot take {value!r}: {error}') from None
    return msg


def _values(text, where):
    import yaml

    try:
        return yaml.safe_load(text) if text else None
    except yaml.YAMLError as error:
        raise CliError(f'{where}: the values are not valid YAML: {" ".join(str(error).split())}') \
            from None


def _interface_class(type_name, kind):
    """Return the class of ``PACKAGE/srv/NAME`` or ``PACKAGE/action/NAME``; CliError if none."""
    import importlib

    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, kind)
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise CliError(f"'{type_name}' is not a {kind} type (expected PACKAGE/{kind}/NAME)")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (AttributeError, ImportError):
        raise CliError(f"unknown {kind} type '{type_name}' (expected PACKAGE/{kind}/NAME of a "
                       'built and sourced package)') from None


def cmd_topic_pub(args):
    """``ros2 topic pub TOPIC TYPE VALUES``: publish at ``--rate``, ``--once`` or ``--times``."""
    from rclpy.qos import QoSProfile

    cls = message_class(args.message_type)
    msg = _fill(cls(), _values(args.values, 'values'), 'values')
    times = 1 if args.once else args.times
    with Session() as session:
        pub = session.node.create_publisher(cls, _topic_name(args.topic_name),
                                            QoSProfile(depth=args.qos_depth))
        print('publisher: beginning loop')
        if times:   # as ros2cli's --wait-matching-subscriptions 1 with --once / --times
            session.spin_until(lambda: pub.get_subscription_count() > 0, args.spin_time)
        count = 0
        while not session.stopped and (times is None or count < times):
            count += 1
            print(f'publishing #{count}: {msg!r}\n')
            pub.publish(msg)
            session.spin_for(1.0 / args.rate if times is None or count < times else 0.5)
    return 0


def cmd_service_call(args):
    """``ros2 service call SERVICE TYPE VALUES``: one request, its response."""
    cls = _interface_class(args.service_type, 'srv')
    request = _fill(cls.Request(), _values(args.values, 'values'), 'values')
    with Session() as session:
        client = session.node.create_client(cls, args.service_name)
        print('waiting for service to become available...')
        if not session.spin_until(client.service_is_ready, args.timeout):
            raise CliError(f"service '{args.service_name}' is not available after "
                           f'{args.timeout:g} s')
        print(f'requester: making request: {request!r}\n')
        future = client.call_async(request)
        if not session.spin_until(future.done, args.timeout):
            raise CliError(f"service '{args.service_name}' did not answer within "
                           f'{args.timeout:g} s')
        print(f'response:\n{future.result()!r}\n')
    return 0


_GOAL_STATUS = {1: 'ACCEPTED', 2: 'EXECUTING', 3: 'CANCELING', 4: 'SUCCEEDED', 5: 'CANCELED',
                6: 'ABORTED'}


def cmd_action_send_goal(args):
    """``ros2 action send_goal ACTION TYPE VALUES [--feedback]``: a goal, to its result."""
    from rclpy.action import ActionClient

    cls = _interface_class(args.action_type, 'action')
    goal = _fill(cls.Goal(), _values(args.values, 'values'), 'values')
    with Session() as session:
        client = ActionClient(session.node, cls, args.action_name)
        print('Waiting for an action server to become available...')
        if not session.spin_until(client.server_is_ready, args.timeout):
            raise CliError(f"action server '{args.action_name}' is not available after "
                           f'{args.timeout:g} s')
        print(f'Sending goal:\n     {_indent(message_to_yaml(goal))}\n')

        def on_feedback(msg):
            print(f'Feedback:\n    {_indent(message_to_yaml(msg.feedback))}\n', flush=True)

        sent = client.send_goal_async(goal, feedback_callback=on_feedback if args.feedback
                                      else None)
        session.spin_until(sent.done, args.timeout)
        handle = sent.result() if sent.done() else None
        if handle is None or not handle.accepted:
            raise CliError('Goal was rejected.')
        print(f'Goal accepted with ID: {bytes(handle.goal_id.uuid).hex()}\n')
        result = handle.get_result_async()
        try:
            session.spin_until(result.done, float('inf'))
        except KeyboardInterrupt:   # Ctrl-C cancels the goal, as ros2cli does
            cancel = handle.cancel_goal_async()
            session.stopped = False
            session.spin_until(lambda: cancel.done() and result.done(), args.timeout)
            if not result.done():
                return 1
        response = result.result()
        print(f'Result:\n    {_indent(message_to_yaml(response.result))}\n')
        print(f'Goal finished with status: {_GOAL_STATUS.get(response.status, response.status)}')
    return 0


def _indent(text, spaces=4):
    return text.rstrip('\n').replace('\n', '\n' + ' ' * spaces)


def _add_call_parsers(verbs):
    service = verbs.add_parser('service', help='call services',
                               description='Various service related sub-commands.')
    service_verbs = service.add_subparsers(dest='service_command', metavar='COMMAND',
                                           required=True)
    call = _verb(service_verbs, 'call', cmd_service_call, 'call a service',
                 'Call a service: prints the request and the response.',
                 epilog="example: ros2 service call /all/takeoff swarm_msgs/srv/Takeoff "
                        "'{height: 0.5, duration: 2.0}'")
    call.add_argument('service_name', help="name of the ROS service (e.g. '/all/takeoff')")
    call.add_argument('service_type', help="type of the service (e.g. 'swarm_msgs/srv/Takeoff')")
    call.add_argument('values', nargs='?', default='{}',
                      help='values of the request as YAML (e.g. "{height: 0.5}")')
    call.add_argument('--timeout', type=_positive_float, default=WAIT_S, metavar='S',
                      help='(stand-in) wait at most S seconds for the service, and as long for '
                           'its answer (default: %(default)s)')

    action = verbs.add_parser('action', help='send goals to actions',
                              description='Various action related sub-commands.')
    action_verbs = action.add_subparsers(dest='action_command', metavar='COMMAND', required=True)
    send = _verb(action_verbs, 'send_goal', cmd_action_send_goal, 'send a goal to an action',
                 'Send a goal and wait for its result (Ctrl-C cancels it).',
                 epilog="example: ros2 action send_goal /swarm/fly_to swarm_msgs/action/FlyTo "
                        "'{goal: {x: 2.0, y: 1.0}}' --feedback")
    send.add_argument('action_name', help="name of the ROS action (e.g. '/swarm/fly_to')")
    send.add_argument('action_type', help="type of the action (e.g. 'swarm_msgs/action/FlyTo')")
    send.add_argument('values', nargs='?', default='{}', help='values of the goal as YAML')
    send.add_argument('-f', '--feedback', action='store_true', help='echo the feedback')
    send.add_argument('--timeout', type=_positive_float, default=WAIT_S, metavar='S',
                      help='(stand-in) wait at most S seconds for the action server and for the '
                           'goal to be accepted (default: %(default)s)')


def _add_node_parser(verbs):
    node = verbs.add_parser('node', help='list and inspect nodes',
                            description='Various node related sub-commands.')
    node_verbs = node.add_subparsers(dest='node_command', metavar='COMMAND', required=True)
    listing = _verb(node_verbs, 'list', cmd_node_list, 'list the nodes of the graph',
                    'Output a list of available nodes, by full name.')
    listing.add_argument('-a', '--all', action='store_true',
                         help='display all nodes, even hidden ones')
    listing.add_argument('-c', '--count-nodes', action='store_true',
                         help='only display the number of nodes discovered')
    _add_graph_spin_time(listing, 'the graph')
    info = _verb(node_verbs, 'info', cmd_node_info,
                 "print a node's topics, services and actions",
                 'Output information about a node: its subscribers, publishers, service '
                 'servers and clients,\nand action servers and clients.')
    info.add_argument('node_name', help="full name of the node (e.g. '/drone0/noise_relay')")
    info.add_argument('--include-hidden', action='store_true',
                      help='display hidden topics, services and actions as well')
    _add_spin_time(info, 'the node to appear (the wait ends once its interfaces have '
                         f'not changed for {SETTLE_S:g} s)', SPIN_TIME_S)


def _add_timeout(parser):
    parser.add_argument('--timeout', type=_positive_float, default=WAIT_S, metavar='S',
                        help='wait at most S seconds for the node and its parameter services, '
                             'and as long for each answer (default: %(default)s)')


def _add_param_parser(verbs):
    param = verbs.add_parser('param', help="list, get and set nodes' parameters",
                             description='Various parameter related sub-commands.')
    param_verbs = param.add_subparsers(dest='param_command', metavar='COMMAND', required=True)
    listing = _verb(param_verbs, 'list', cmd_param_list, 'list the parameters of nodes',
                    'Output a list of available parameters: of the node named, or of every '
                    'node (each under\na "/node:" line).')
    listing.add_argument('node_name', nargs='?', help='full name of the node (default: all)')
    listing.add_argument('--filter', metavar='REGEX',
                         help='only list the parameters that match this regular expression')
    listing.add_argument('--include-hidden-nodes', action='store_true',
                         help='consider hidden nodes as well')
    listing.add_argument('--param-prefixes', nargs='+', default=[], metavar='PREFIX',
                         help='only list the parameters with these prefixes')
    listing.add_argument('--param-type', action='store_true',
                         help='print the type of each parameter after its name')
    _add_graph_spin_time(listing, 'the graph (without NODE_NAME)')
    _add_timeout(listing)

    get = _verb(param_verbs, 'get', cmd_param_get, 'print the value of a parameter',
                'Get a parameter: prints e.g. "Double value is: 0.3".')
    get.add_argument('node_name', help="full name of the node (e.g. '/drone0/noise_relay')")
    get.add_argument('parameter_name', help='name of the parameter')
    get.add_argument('--hide-type', action='store_true', help='print the value alone')
    _add_timeout(get)

    set_ = _verb(param_verbs, 'set', cmd_param_set, 'set the value of a parameter',
                 'Set a parameter. The value is read as YAML, as ros2cli reads it: 0.5 is a '
                 'double, 1 an\ninteger, true a boolean, [1, 2] an integer array, anything else '
                 'a string. Prints\n"Set parameter successful", or "Setting parameter failed: '
                 'REASON" on stderr with exit\nstatus 1 when the node refuses the value.',
                 epilog='example: ros2 param set /drone1/noise_relay position_sigma 0.5')
    set_.add_argument('node_name', help="full name of the node (e.g. '/drone0/noise_relay')")
    set_.add_argument('parameter_name', help='name of the parameter')
    set_.add_argument('value', help='value of the parameter (YAML)')
    _add_timeout(set_)


def build_parser():
    """Return the argument parser of the stand-in."""
    parser = argparse.ArgumentParser(
        prog='ros2',
        description="Stand-in for ros2cli with the verbs run, pkg, topic, node, param, service "
                    "and action (this "
                    "workspace's venv has no ros2cli). A real ROS 2 install replaces it.")
    verbs = parser.add_subparsers(dest='verb', metavar='VERB')
    run = verbs.add_parser('run', help='run an executable of a package',
                           description='Run a package specific executable.')
    run.add_argument('--prefix', help='prefix command, e.g. "gdb -ex run --args"')
    run.add_argument('package', help='package name')
    run.add_argument('executable', help='executable name')
    run.add_argument('argv', nargs=argparse.REMAINDER,
                     help='arguments of the executable, --ros-args included')
    pkg = verbs.add_parser('pkg', help='list packages and their executables')
    pkg_verbs = pkg.add_subparsers(dest='pkg_command', metavar='COMMAND', required=True)
    pkg_verbs.add_parser('list', help='list the packages of the ament index')
    prefix = pkg_verbs.add_parser('prefix', help='print the install prefix of a package')
    prefix.add_argument('package')
    executables = pkg_verbs.add_parser('executables', help='list executables of packages')
    executables.add_argument('package', nargs='?')
    _add_topic_parser(verbs)
    _add_node_parser(verbs)
    _add_param_parser(verbs)
    _add_call_parsers(verbs)
    return parser


def _run(parser, argv):
    """Run `ros2 run`: everything after PACKAGE EXECUTABLE belongs to the executable."""
    # `--help` included, so argparse only sees the head of the command line.
    rest, prefix = argv[1:], None
    if rest[:1] == ['--prefix'] and len(rest) > 1:
        prefix, rest = rest[1], rest[2:]
    elif rest and rest[0].startswith('--prefix='):
        prefix, rest = rest[0].split('=', 1)[1], rest[1:]
    if len(rest) < 2 or rest[0].startswith('-'):
        parser.parse_args(['run', *rest[:2]])
    return cmd_run(argparse.Namespace(prefix=prefix, package=rest[0], executable=rest[1],
                                      argv=rest[2:]))


def main(argv=None):
    """Run the stand-in; return the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    if argv and argv[0] == 'run':
        return _run(parser, argv)
    args = parser.parse_args(argv)
    if args.verb == 'pkg':
        args.func = cmd_pkg
    if not hasattr(args, 'func'):
        parser.print_help()
        return 0 if args.verb is None else 2
    try:
        return args.func(args)
    except CliError as error:
        return _fail(error)
    except KeyboardInterrupt:   # Ctrl-C before a verb's loop took over the signal
        return 130
    except BrokenPipeError:     # e.g. `ros2 topic echo ... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    sys.exit(main())
