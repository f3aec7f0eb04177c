"""Serve every topic of the graph live over the Foxglove WebSocket protocol.

What foxglove_bridge does for a ROS install, with the ``foxglove-sdk`` package from PyPI:
:class:`LiveServer` taps every topic as it appears (:class:`swarm_sim.ros.recorder.GraphTap`),
advertises it as a channel with its ``ros2msg`` schema and ``cdr`` encoding, and forwards each
message's serialized bytes, untouched, to the connected clients. Open Foxglove, choose "Open
connection", and connect to ``ws://localhost:8765``: the 3D panel draws ``/swarm/markers``,
the plot panels take ``/drone<i>/odom`` or ``/swarm/metrics``. ``swarm_up --foxglove`` starts
one for the flight.
"""

import time

from swarm_sim.ros.recorder import GraphTap


DEFAULT_PORT = 8765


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
        try:
            self.server = foxglove.start_server(name='swarm_stack', host=host, port=port,
                                                context=self._context)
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
