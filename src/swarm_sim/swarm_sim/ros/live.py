"""Serve every topic of the graph live over the Foxglove WebSocket protocol.

What foxglove_bridge does for a ROS install, with the ``foxglove-sdk`` package from PyPI:
:class:`LiveServer` taps every topic as it appears (:class:`swarm_sim.ros.recorder.GraphTap`),
advertises it as a channel with its ``ros2msg`` schema and ``cdr`` encoding, and forwards each
message's serialized bytes, untouched, to the connected clients. Open Foxglove, choose "Open
connection", and connect to ``ws://localhost:8765``: the 3D panel draws ``/swarm/markers``,
the plot panels take ``/drone<i>/odom`` or ``/swarm/metrics``. ``swarm_up --foxglove`` starts
one for the flight.

Clients may publish (the protocol's ``clientPublish``) on ``/swarm/goal`` and
``/clicked_point``, ``geometry_msgs/msg/PointStamped`` in ``cdr`` or ``json``: the 3D panel's
publish-point tool, so that a click sends the swarm there (``swarm_sim.ros.commands``). Other
topics or types are refused with a warning.
"""

import json
import time

from swarm_sim.ros.recorder import GraphTap


DEFAULT_PORT = 8765
#: What clients may publish: topic -> ROS type (geometry_msgs/msg/PointStamped).
CLIENT_TOPICS = ('/swarm/goal', '/clicked_point')
POINT_STAMPED = ('geometry_msgs/msg/PointStamped', 'geometry_msgs/PointStamped')


class LiveServer(GraphTap):
    """A Foxglove WebSocket server of every topic of ``node``'s graph, on ``host:port``.

    Raises OSError (one line) when the port cannot be bound. Messages are stamped with the wall
    time they arrived, as foxglove_bridge stamps them; the sim time is in their headers.
    """

    def __init__(self, node, port=DEFAULT_PORT, host='127.0.0.1', scan_period_s=0.5):
        import foxglove

        super().__init__(node, scan_period_s, label='live server')
        self._foxglove = foxglove
        self._context = foxglove.Context()
        from foxglove.websocket import Capability

        self._publishers = {}   # client channel key -> (ROS publisher, encoding)
        try:
            self.server = foxglove.start_server(
                name='swarm_stack', host=host, port=port, context=self._context,
                capabilities=[Capability.ClientPublish], supported_encodings=['cdr', 'json'],
                server_listener=_ClientPublishing(self))
        except Exception as error:  # noqa: BLE001 - the SDK raises its own error types
            raise OSError(f'cannot serve Foxglove on {host}:{port}: {error}') from None
        self.port = self.server.port
        self.host = host
        self.start()

    @property
    def url(self):
        """The address clients connect to."""
        return f'ws://{"localhost" if self.host in ("127.0.0.1", "::1") else self.host}:' \
               f'{self.port}'

    def open_channel(self, topic, ros_type, definition, publishers=()):
        """Advertise ``topic`` to the clients, with its type's ``ros2msg`` schema."""
        fox = self._foxglove
        schema = fox.Schema(name=ros_type, encoding='ros2msg', data=definition.encode())
        return fox.Channel(topic, schema=schema, message_encoding='cdr',
                           context=self._context)

    def write(self, channel, data):
        """Forward one serialized message to the clients subscribed to its channel."""
        channel.log(bytes(data), log_time=time.time_ns())

    def close(self):
        """Stop taking messages and stop the server (the clients are disconnected)."""
        if self._done:
            return
        self._stop()
        for channel in self._channels.values():
            channel.close()
        self.server.stop()


class _ClientPublishing:
    """The server's listener: client channels on CLIENT_TOPICS become ROS publishers.

    Its callbacks run on the server's thread; rclpy's publish may be called from it.
    """

    def __init__(self, live):
        self.live = live

    def _key(self, client, channel_id):
        return (getattr(client, 'id', client), channel_id)

    def on_client_advertise(self, client, channel):
        from geometry_msgs.msg import PointStamped

        node = self.live.node
        if channel.topic not in CLIENT_TOPICS or channel.schema_name not in POINT_STAMPED or \
                channel.encoding not in ('cdr', 'json'):
            node.get_logger().warning(
                f'live server: a client advertised {channel.topic} ({channel.schema_name}, '
                f'{channel.encoding}); clients may publish only {", ".join(CLIENT_TOPICS)} '
                '(geometry_msgs/msg/PointStamped, cdr or json)')
            return
        publisher = node.create_publisher(PointStamped, channel.topic, 10)
        self.live._publishers[self._key(client, channel.id)] = (publisher, channel.encoding)

    def on_client_unadvertise(self, client, client_channel_id):
        entry = self.live._publishers.pop(self._key(client, client_channel_id), None)
        if entry is not None:
            self.live.node.destroy_publisher(entry[0])

    def on_message_data(self, client, client_channel_id, data):
        entry = self.live._publishers.get(self._key(client, client_channel_id))
        if entry is None:
            return
        publisher, encoding = entry
        try:
            msg = _point_stamped(bytes(data), encoding)
        except (ValueError, TypeError, KeyError) as error:
            self.live.node.get_logger().warning(f'live server: a client message on '
                                                f'{publisher.topic_name} does not decode: '
                                                f'{error}')
            return
        publisher.publish(msg)


def _point_stamped(data, encoding):
    """Decode a client's PointStamped (CDR bytes, or JSON as the Foxglove app writes it)."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import deserialize_message

    if encoding == 'cdr':
        return deserialize_message(data, PointStamped)
    fields = json.loads(data)
    msg = PointStamped()
    msg.header.frame_id = str(fields.get('header', {}).get('frame_id', ''))
    point = fields['point']
    msg.point.x, msg.point.y, msg.point.z = (float(point.get(k, 0.0)) for k in 'xyz')
    return msg
