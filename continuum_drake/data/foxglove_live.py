"""``FoxgloveLive``: a recording's topics served live over Foxglove's WebSocket protocol
(``foxglove-sdk``), ROS 2 messages in CDR with their ``ros2msg`` schemas, so Foxglove's panels
(3D, plots, raw messages) show a running simulation, master or slave (docs/data.md)."""

from continuum_drake.data import cdr, ros_types
from continuum_drake.data.rosbag import Topic
from continuum_drake.validation import require_instance, require_int

LATCHED_REPEAT_NS = 1_000_000_000
"""How often a latched topic's last message is sent again [ns of recorded time] (and on every
new subscription), so a client that joins late still gets /robot_description."""


class FoxgloveLive:
    """Serves ``topics`` (``Topic``s) on ``host``:``port`` (0: a free port; ``port`` then
    holds it). ``write(topic, message, time_ns)`` sends a message dictionary (``ros_types``)
    to the subscribed clients; ``close`` stops the server."""

    def __init__(
        self, topics: list, port: int, host: str = "127.0.0.1", name: str = "continuum_drake"
    ) -> None:
        import foxglove
        from foxglove.websocket import ServerListener

        require_int("port", port, 0, 65535)
        require_instance("host", host, str)
        for topic in topics:
            require_instance("topics[...]", topic, Topic)
        self.context = foxglove.Context()
        self.topics = {t.name: t for t in topics}
        self.channels = {}
        for topic in topics:
            definition = ros_types.msgdef(topic.typename)
            schema = foxglove.Schema(
                name=topic.typename, encoding="ros2msg", data=definition.encode()
            )
            self.channels[topic.name] = foxglove.Channel(
                topic.name, schema=schema, message_encoding="cdr", context=self.context
            )
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._repeat_at = None
        live = self

        class Listener(ServerListener):
            def on_subscribe(self, client, channel) -> None:
                held = live._latched.get(channel.topic)
                if held is not None:
                    live.channels[channel.topic].log(held[0], log_time=held[1])

        self.server = foxglove.start_server(
            name=name, host=host, port=port, context=self.context, server_listener=Listener()
        )
        self.port = self.server.port
        self.closed = False

    def write(self, topic: str, message: dict, time_ns: int) -> None:
        """Send ``message`` on ``topic`` stamped ``time_ns``."""
        if self.closed:
            raise ValueError("the live view is closed")
        if topic not in self.topics:
            raise ValueError(f"topic must be one of {sorted(self.topics)}, got {topic!r}")
        data = cdr.encode(self.topics[topic].typename, message)
        self.channels[topic].log(data, log_time=int(time_ns))
        if self.topics[topic].latched:
            self._latched[topic] = (data, int(time_ns))
        if self._repeat_at is None:
            self._repeat_at = int(time_ns) + LATCHED_REPEAT_NS
        elif time_ns >= self._repeat_at:
            self._repeat_at = int(time_ns) + LATCHED_REPEAT_NS
            for name, (held, _) in self._latched.items():
                self.channels[name].log(held, log_time=int(time_ns))

    def close(self) -> None:
        """Stop the server (idempotent)."""
        if not self.closed:
            self.closed = True
            self.server.stop()


__all__ = ["LATCHED_REPEAT_NS", "FoxgloveLive"]
