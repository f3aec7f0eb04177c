"""Record every topic of the graph to an MCAP file (what rosbag2 writes; Foxglove reads it).

Serialized messages are written as they arrive (raw CDR, no deserialization), with the
``ros2msg`` schema of each type assembled from the ``.msg`` files of the ament index the way
rosbag2 does. Topics are discovered while the graph runs; each subscription mirrors the
reliability and durability of the topic's publishers, so latched topics are recorded too.
"""

import importlib
from pathlib import Path
import re
import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


_PRIMITIVES = {
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring',
}
_SEPARATOR = '=' * 80


def _msg_file(ros_type):
    from ament_index_python.packages import get_package_share_directory

    package, kind, name = ros_type.split('/')
    return Path(get_package_share_directory(package)) / kind / f'{name}.msg'


def _field_types(text, package):
    """Yield the non-primitive ``pkg/msg/Name`` types of the fields of a ``.msg`` text."""
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        base = re.sub(r'(<=\d+)?(\[[^\]]*\])?$', '', line.split()[0])  # string<=5[<=3]
        if base in _PRIMITIVES:
            continue
        if base == 'Header':
            yield 'std_msgs/msg/Header'
        elif '/' in base:
            pkg, name = base.split('/')[0], base.split('/')[-1]
            yield f'{pkg}/msg/{name}'
        else:
            yield f'{package}/msg/{base}'


def message_definition(ros_type):
    """Return the full ``ros2msg`` definition of ``pkg/msg/Name`` with its dependencies."""
    main = _msg_file(ros_type).read_text()
    parts, seen, queue = [main], {ros_type}, list(_field_types(main, ros_type.split('/')[0]))
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_file(dep).read_text()
        package, _, name = dep.split('/')
        parts.append(f'{_SEPARATOR}\nMSG: {package}/{name}\n{text}')
        queue.extend(_field_types(text, package))
    return '\n'.join(parts)


class McapRecorder:
    """Subscribes to every topic that appears and writes what arrives to ``path``."""

    def __init__(self, node, path, scan_period_s=0.5):
        from mcap.writer import CompressionType, Writer
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.path = Path(path)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library='swarm_sim recorder')
        self._schemas = {}
        self._channels = {}
        self._subscriptions = []
        self.count = 0
        self._timer = node.create_timer(scan_period_s, self._scan,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._scan()

    def _scan(self):
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._channels or len(types) != 1 or topic.endswith('/_action/status'):
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            ros_type = types[0]
            try:
                msg_class = _message_class(ros_type)
                if ros_type not in self._schemas:
                    self._schemas[ros_type] = self._writer.register_schema(
                        name=ros_type.replace('/msg/', '/'), encoding='ros2msg',
                        data=message_definition(ros_type).encode())
            except (OSError, ValueError, AttributeError, ModuleNotFoundError):
                continue
            channel = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=self._schemas[ros_type])
            self._channels[topic] = channel
            self._subscriptions.append(self.node.create_subscription(
                msg_class, topic, lambda data, c=channel: self._write(c, data),
                _mirror_qos(publishers), raw=True))

    def _write(self, channel, data):
        now = time.time_ns()
        self._writer.add_message(channel_id=channel, log_time=now, publish_time=now,
                                 data=bytes(data), sequence=self.count)
        self.count += 1

    def close(self):
        """Finish the file (the summary section makes it indexable)."""
        if self._stream.closed:
            return
        self._writer.finish()
        self._stream.close()


def _message_class(ros_type):
    package, kind, name = ros_type.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _mirror_qos(publishers):
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  for p in publishers)
    return QoSProfile(
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
