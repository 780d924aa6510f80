"""The Foxglove WebSocket server of the live view, without ROS: topics in, CDR bytes through.

Foxglove (protocol ``foxglove.websocket.v1``) gets one channel per topic, advertised with the
topic's ``pkg/msg/Type`` schema in ``ros2msg`` encoding (the text :mod:`tugwar_ros.recording.schema`
builds, the same the recorder writes into MCAP files) and message encoding ``cdr``; every message
is the serialized bytes as received, so Foxglove decodes it exactly as it decodes a recording.
"""

from __future__ import annotations

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import schema as mcap_schema
from tugwar_ros.validation import Range

DEFAULT_HOST = "127.0.0.1"  # loopback: nothing leaves this machine unless asked for
DEFAULT_PORT = 8765  # Foxglove's default WebSocket port
MAX_TOPICS = 1000  # channels at most (each advertised to every client)
PORT = Range(0, 65535, integer=True, unit="(0: any free port)")  # a TCP port
MESSAGE_BACKLOG = 1024  # outgoing messages buffered per client; the oldest is dropped beyond


def check_port(port) -> int:
    """A TCP port for the server: 0 (any free port) .. 65535."""
    return PORT.check(port, "", "live view port")


def _latched_resend(server: LiveServer):
    """The server listener: a client that subscribes to a latched topic gets its last message
    (foxglove's ServerListener gives the other callbacks; imported here, as foxglove is)."""
    from foxglove.websocket import ServerListener

    class LatchedResend(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            server.resend_latched(channel.topic)

    return LatchedResend()


class LiveServer:
    """One Foxglove WebSocket server with a channel per forwarded topic."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "tugwar_ros live view",
                 max_topics: int = MAX_TOPICS):
        import foxglove

        if not isinstance(host, str) or not host.strip() or any(ord(c) < 32 for c in host):
            raise TugwarInputError(f"live view host = {str(host)[:80]!r}: allowed: an address to listen on, "
                                   "e.g. 127.0.0.1")
        self.max_topics = max_topics
        self.channels: dict[str, object] = {}
        self.message_counts: dict[str, int] = {}
        self._latched: dict[str, tuple[bytes, int] | None] = {}  # topic -> its last message, sent on subscribe
        self._foxglove = foxglove
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=host, port=check_port(port), context=self._context,
                                                 message_backlog_size=MESSAGE_BACKLOG,
                                                 server_listener=_latched_resend(self))
        except RuntimeError as error:
            reason = " ".join(str(error).split())[:160]
            raise TugwarInputError(f"live view: cannot listen on host {host!r}, port {port} ({reason}); allowed: a "
                                   "free port on an address of this machine") from None
        self.host = host
        self.port = self._server.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host  # an IPv6 address in a URL: brackets
        return f"ws://{host}:{self.port}"

    def add_topic(self, topic: str, type_name: str, latched: bool = False) -> bool:
        """Advertise ``topic``; False if it is already there or the topic limit is reached.  A
        ``latched`` topic (published transient local: marker geometry, sent once) keeps its last
        message for every client that subscribes later, as a late ROS subscriber would get it.

        Raises TugwarInputError if the type's definition cannot be found (not installed).
        """
        if topic in self.channels or len(self.channels) >= self.max_topics:
            return False
        schema = self._foxglove.Schema(name=mcap_schema.full_type_name(type_name),
                                       encoding=mcap_schema.SCHEMA_ENCODING,
                                       data=mcap_schema.message_definition(type_name).encode())
        self.channels[topic] = self._foxglove.Channel(topic, schema=schema,
                                                      message_encoding=mcap_schema.MESSAGE_ENCODING,
                                                      context=self._context)
        self.message_counts[topic] = 0
        if latched:
            self._latched[topic] = None
        return True

    def forward(self, topic: str, data: bytes, log_time: int) -> None:
        """Send one serialized message (CDR bytes) of ``topic``, stamped ``log_time`` ns, to its subscribers."""
        channel = self.channels.get(topic)
        if channel is None:
            return
        self.message_counts[topic] += 1
        if topic in self._latched:
            self._latched[topic] = (bytes(data), int(log_time))
        channel.log(bytes(data), log_time=int(log_time))

    def resend_latched(self, topic: str) -> None:
        """Send a latched topic's last message again (a client has just subscribed to it)."""
        last = self._latched.get(topic)
        if last is not None:
            self.channels[topic].log(last[0], log_time=last[1])

    def close(self) -> None:
        for channel in self.channels.values():
            channel.close()
        self.channels.clear()
        self._server.stop()
