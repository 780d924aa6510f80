"""``recorder``: record the lab's topics into one MCAP file per run, like ``ros2 bag record -s mcap``.

The node discovers topics and their types from the ROS graph (every ``discovery_period``),
subscribes raw to each selected topic once it has a publisher (QoS adapted to the publishers'
offers, as rosbag2 does) and hands the serialized bytes unchanged to
:class:`~tugwar_ros.recording.writer.McapRecordingWriter`; log time = receive time (the ROS clock
when ``use_sim_time`` is set), publish time = the DDS source timestamp.

Use it in any executor (``RecorderNode(context=..., parameter_overrides=[...])``) and call
``close()`` (or ``destroy_node()``) when the run ends; the executable (``main``) also finalizes
the file on SIGINT and SIGTERM.  After SIGKILL, ``tugwar recover`` restores every completed chunk.
"""

from __future__ import annotations

import atexit
import re
import sys
import threading
import time
import weakref
from datetime import datetime
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.nodes import parameters as params
from tugwar_ros.nodes.parameters import Spec
from tugwar_ros.recording import MAX_TOPICS
from tugwar_ros.recording import metadata as mcap_metadata
from tugwar_ros.recording import qos as mcap_qos
from tugwar_ros.recording import schema as mcap_schema
from tugwar_ros.recording.writer import McapRecordingWriter, RecordingWriteError

DEFAULT_EXCLUDE = r"/rosout|/parameter_events|.*/_action/.*|.*/_service_event"
# messages per topic that may wait while the recorder compresses and fsyncs a chunk: 2 s at 5,000 msg/s
# (a 0.4 s stall on a loaded machine dropped 2,000 of them with a depth of 1,000)
DEFAULT_QUEUE_DEPTH = 10_000


def default_output_path(directory: str = "runs") -> Path:
    """``runs/<YYYYmmdd-HHMMSS>.mcap`` (with a counter if that name is taken)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    path = Path(directory) / f"{stamp}.mcap"
    counter = 1
    while path.exists():
        path = Path(directory) / f"{stamp}-{counter}.mcap"
        counter += 1
    return path


class _ChannelSink:
    """The raw-subscription callback of one channel: (bytes, MessageInfo) -> writer.

    After the message the executor hands over, it takes up to ``DRAIN_LIMIT`` more messages
    already waiting on the same subscription directly from its handle: a burst costs one executor
    dispatch instead of one per message (the executor's own per-callback overhead is what limits
    a Python subscriber), and the limit keeps the other callbacks of the executor served.
    """

    DRAIN_LIMIT = 500
    __slots__ = ("writer", "channel_id", "clock", "count", "subscription", "message_type", "lock")

    def __init__(self, writer: McapRecordingWriter, channel_id: int, clock, message_type, lock):
        self.lock = lock
        self.writer = writer
        self.channel_id = channel_id
        self.clock = clock
        self.count = 0
        self.subscription = None
        self.message_type = message_type

    def _write(self, data, info) -> None:
        log_time = self.clock.now().nanoseconds if self.clock is not None else info["received_timestamp"]
        self.count += 1
        self.writer.add_message(self.channel_id, log_time, info["source_timestamp"], data,
                                info.get("publication_sequence_number", 0))

    def __call__(self, data, info):
        with self.lock:
            if self.writer.closed or self.writer.failure:
                return
            try:
                self._write(data, info)
                self._drain()
            except RecordingWriteError:
                pass  # the writer keeps the failure; the recorder's owner sees ``failed`` and stops

    def _drain(self) -> None:
        subscription = self.subscription
        if subscription is None:
            return
        try:
            with subscription.handle:
                take = subscription.handle.take_message
                for _ in range(self.DRAIN_LIMIT):
                    taken = take(self.message_type, True)
                    if taken is None:
                        break
                    self._write(*taken)
        except InvalidHandle:
            pass  # destroyed while draining: the recording is closing


SPECS = (  # every one read-only: a recording's settings are fixed when its file opens
    Spec("output", "", "MCAP file to write; empty: runs/<date-time>.mcap", read_only=True,
         constraint="an MCAP file path that does not exist yet, or empty"),
    Spec("topics", [""], "topics to record (relative names resolve in this node's namespace); empty: all (a "
         "recorder in a namespace: all of its namespace, so that two labs on one domain record only their own)",
         read_only=True, constraint="a list of topic names"),
    Spec("topic_regex", "", "record topics whose full name matches this regex (with `topics`: either)",
         read_only=True, constraint="a Python regular expression, or empty"),
    Spec("exclude_regex", DEFAULT_EXCLUDE, "never record topics whose full name matches this regex",
         read_only=True, constraint="a Python regular expression, or empty"),
    Spec("discovery_period", 0.25, "time between graph scans for new topics, s", low=1e-3, high=3600.0,
         read_only=True),
    Spec("chunk_size", 256 * 1024, "bytes of messages per MCAP chunk at most", low=1024, high=1 << 30,
         read_only=True),
    Spec("chunk_seconds", 0.5, "time span of the data in one chunk at most (what a crash can lose), s", low=1e-3,
         high=3600.0, read_only=True),
    Spec("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none"), read_only=True),
    Spec("fsync", True, "fsync every completed chunk (durable against power loss)", read_only=True),
    Spec("queue_depth", DEFAULT_QUEUE_DEPTH, "subscription queue depth per topic (keep-last): messages waiting "
         "while the recorder is busy before the oldest are dropped", low=1, high=1_000_000, read_only=True),
    Spec("lab_file", "", "lab file to save in the recording, with every motor file it names", read_only=True,
         constraint="a lab YAML path, or empty"),
    Spec("metadata_files", [""], "other files to attach to the recording", read_only=True,
         constraint="a list of file paths"),
    Spec("record_parameters", True, "save every discovered node's parameters", read_only=True),
)


class RecorderNode(Node):
    """Record topics of the graph into an MCAP file (see the module docstring)."""

    DRAIN_PASSES = 1000  # drain(): passes over the queues at most (a foreign publisher never ends it)

    def __init__(self, node_name: str = "recorder", **kwargs):
        super().__init__(node_name, **kwargs)

        params.declare(self, SPECS)
        params.guard_start_only(self)
        value = params.values(self, SPECS)
        output = value["output"]
        self._topics = [self._absolute(name) for name in value["topics"] if name]
        regex, exclude = value["topic_regex"], value["exclude_regex"]
        self._discovery_period = value["discovery_period"]
        chunk_size, chunk_seconds = value["chunk_size"], value["chunk_seconds"]
        compression, fsync = value["compression"], value["fsync"]
        self._queue_depth = value["queue_depth"]
        lab_file = value["lab_file"]
        extra_files = [name for name in value["metadata_files"] if name]
        self._record_parameters = value["record_parameters"]
        try:
            self._topic_regex = re.compile(regex) if regex else None
            self._exclude = re.compile(exclude) if exclude else None
        except re.error as error:
            raise TugwarInputError(f"recorder: bad topic regex: {error}") from None

        from tugwar_ros import __version__

        # read every file to save before the recording file exists: a bad one refuses the run cleanly
        attachments = mcap_metadata.lab_files(lab_file) if lab_file else []
        attachments += mcap_metadata.extra_files(extra_files)
        self.output_path = Path(output) if output else default_output_path()
        self._writer = McapRecordingWriter(self.output_path, chunk_size=chunk_size, chunk_seconds=chunk_seconds,
                                           compression=compression, fsync=fsync,
                                           library=f"tugwar_ros {__version__} recorder")
        self._lock = threading.RLock()  # the writer is shared with close() from other threads
        self._channels: dict[str, int] = {}
        self._sinks: dict[str, _ChannelSink] = {}
        self._raw_subscriptions: dict = {}
        self._warned: set[str] = set()
        self._known_nodes: set[str] = set()
        self._parameter_requests: dict = {}
        self._saved_parameters: set[str] = set()
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._writer.add_metadata(mcap_metadata.RUN_METADATA, mcap_metadata.run_metadata(self.context.get_domain_id()))
        for name, data, media_type in attachments:
            self._writer.add_attachment(name, data, media_type)
        # wall-clock (steady) timers: in sim time they must run before /clock starts and not 20x faster
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(self._discovery_period, self._discover, clock=steady)
        self._flush_timer = self.create_timer(min(chunk_seconds / 2, 0.25), self._flush_if_due, clock=steady)
        _open_recorders.add(self)
        self.context.on_shutdown(self._close_writer)
        self.get_logger().info(f"recording to {self.output_path}")
        self._discover()

    # -- public API ------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages received so far (all channels)."""
        return sum(sink.count for sink in self._sinks.values())

    @property
    def failed(self) -> bool:
        """True once a write failed (disk full, I/O error): the recording has stopped."""
        return bool(self._writer.failure)

    def raise_if_failed(self) -> None:
        """Finish the file as far as possible and raise the failure as one line, if a write failed."""
        if self._writer.failure:
            self.close()
            raise RecordingWriteError(self._writer.failure)

    @property
    def recorded_topics(self) -> list[str]:
        return sorted(self._channels)

    def add_metadata(self, name: str, data: dict) -> None:
        """Save a string -> string Metadata record (for example the lab's results)."""
        with self._lock:
            self._writer.add_metadata(name, data)

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        """Save a whole file's bytes as an Attachment."""
        with self._lock:
            self._writer.add_attachment(name, data, media_type)

    def add_file(self, path, name: str | None = None, media_type: str | None = None) -> None:
        """Attach a file from disk (under ``files/<file name>`` unless a name is given)."""
        default_name, data, default_type = mcap_metadata.extra_file(path)
        self.add_attachment(name or default_name, data, media_type or default_type)

    def add_node_parameters(self, node: Node) -> None:
        """Save an in-process node's parameters as metadata ``parameters/<namespace>/<node>``."""
        values = {name: parameter.value for name, parameter in node.get_parameters_by_prefix('').items()}
        full_name = node.get_fully_qualified_name()
        with self._lock:
            self._known_nodes.add(full_name)
            self._saved_parameters.add(full_name)  # a service request still in flight is ignored
            self._writer.add_metadata(mcap_metadata.PARAMETERS_PREFIX + full_name,
                                      mcap_metadata.parameters_metadata(values))

    def drain(self, settle: float = 0.0) -> int:
        """Write the messages already waiting in the subscriptions' queues, which no executor will
        hand over once the run stops spinning: with ``settle`` > 0, until none has come for
        ``settle`` s (at most 20 ``settle``), for messages still in flight.  A lab stopped by the
        selector's final ``done`` status had ended its recording one status short: the observer
        that stopped it took the status before the recorder did.  Returns the messages written."""
        written, deadline = 0, time.monotonic() + 20 * settle
        quiet_since = time.monotonic()
        for _ in range(self.DRAIN_PASSES):
            with self._lock:
                if self._writer.closed or self._writer.failure:
                    return written
                before = self.message_count
                try:
                    for sink in self._sinks.values():
                        sink._drain()
                except RecordingWriteError:
                    return written  # kept in ``failed``
                taken = self.message_count - before
            written += taken
            now = time.monotonic()
            if taken:  # a backlog: take the rest of it at once
                quiet_since = now
                continue
            if now - quiet_since >= settle or now >= deadline:
                break
            time.sleep(min(0.01, settle))
        return written

    def close(self) -> None:
        """Finish the file (last chunk, summary, footer), with what waits in the queues. Idempotent;
        the node stays usable."""
        if self._writer.closed:
            return
        self.drain()
        for topic, subscription in list(self._raw_subscriptions.items()):
            self._sinks[topic].subscription = None
            try:
                self.destroy_subscription(subscription)
            except Exception:  # noqa: BLE001 - context already shut down: nothing left to destroy
                pass
        self._raw_subscriptions.clear()
        self._close_writer()

    def _close_writer(self) -> None:
        """Write the summary (also called when the context shuts down, e.g. by rclpy's SIGINT handler)."""
        with self._lock:
            if self._writer.closed:
                return
            try:
                self._writer.close()
            except RecordingWriteError:
                pass  # kept in the writer's ``failure``; the file ends at its last complete record
        _open_recorders.discard(self)
        try:
            self.get_logger().info(f"wrote {self._writer.message_count} messages on {len(self._channels)} topics "
                                   f"to {self.output_path}")
        except Exception:  # noqa: BLE001 - logging may be finalized at shutdown
            pass

    def _flush_if_due(self) -> None:
        with self._lock:
            if not self._writer.closed and not self._writer.failure:
                try:
                    self._writer.flush_if_due()
                except RecordingWriteError:
                    pass  # kept in ``failed``

    def destroy_node(self):
        self.close()
        return super().destroy_node()

    # -- discovery -------------------------------------------------------------------------------
    def _absolute(self, name: str) -> str:
        if name.startswith("/"):
            return name
        namespace = self.get_namespace().rstrip("/")
        return f"{namespace}/{name}"

    def _selected(self, topic: str) -> bool:
        if self._exclude is not None and self._exclude.fullmatch(topic) and topic not in self._topics:
            return False
        if not self._topics and self._topic_regex is None:
            return self._in_own_namespace(topic)
        return topic in self._topics or bool(self._topic_regex and self._topic_regex.fullmatch(topic))

    def _in_own_namespace(self, name: str) -> bool:
        """Whether a topic or node's full name is under this recorder's namespace (all are, at /)."""
        namespace = self.get_namespace().rstrip("/")
        return not namespace or name.startswith(namespace + "/")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _discover(self) -> None:
        with self._lock:
            if not self._writer.closed and not self._writer.failure:
                try:
                    self._discover_locked()
                except RecordingWriteError:
                    pass  # kept in ``failed``

    def _discover_locked(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or not self._selected(topic):
                continue
            if len(self._channels) >= MAX_TOPICS:  # a peer flooding the graph cannot make the recorder fall behind
                self._warn_once("max_topics", f"not recording {topic} nor any further topic: at most {MAX_TOPICS} "
                                "topics are recorded (choose with topics / topic_regex)")
                break
            if len(types) != 1:
                self._warn_once(topic, f"not recording {topic}: it has several types {types}")
                continue
            publishers = [info for info in self.get_publishers_info_by_topic(topic)
                          if not (info.node_name == self.get_name() and info.node_namespace == self.get_namespace())]
            if not publishers:
                continue
            try:
                self._subscribe(topic, types[0], publishers)
            except TugwarInputError as error:
                self._warn_once(topic, f"not recording {topic}: {error}")
        if self._record_parameters:
            self._request_parameters()

    def _subscribe(self, topic: str, type_name: str, publishers) -> None:
        message_type = mcap_schema.message_class(type_name)
        definition = mcap_schema.message_definition(type_name)
        offered = [info.qos_profile for info in publishers]
        hashes = {str(info.topic_type_hash) for info in publishers if str(getattr(info, "topic_type_hash", ""))}
        type_hash = sorted(hashes)[0] if len(hashes) == 1 else mcap_schema.type_hash(type_name)
        schema_id = self._writer.add_schema(mcap_schema.full_type_name(type_name), mcap_schema.SCHEMA_ENCODING,
                                            definition.encode())
        channel_id = self._writer.add_channel(topic, mcap_schema.MESSAGE_ENCODING, schema_id, {
            "offered_qos_profiles": mcap_qos.profiles_yaml(offered), "topic_type_hash": type_hash})
        sink = _ChannelSink(self._writer, channel_id, self.get_clock() if self._sim_time else None, message_type,
                            self._lock)
        self._channels[topic] = channel_id
        self._sinks[topic] = sink
        self._raw_subscriptions[topic] = sink.subscription = self.create_subscription(
            message_type, topic, sink, mcap_qos.subscription_profile(offered, self._queue_depth), raw=True)
        self.get_logger().info(f"recording {topic} [{type_name}]")

    def _request_parameters(self) -> None:
        """Ask every node in the graph once for its parameters (asynchronously, never blocking)."""
        from rcl_interfaces.srv import GetParameters, ListParameters

        own = self.get_fully_qualified_name()
        for name, namespace in self.get_node_names_and_namespaces():
            full_name = f"{namespace.rstrip('/')}/{name}"
            if (full_name == own or full_name in self._known_nodes or name.startswith("_")
                    or not self._in_own_namespace(full_name)):
                continue
            self._known_nodes.add(full_name)
            self._parameter_requests[full_name] = (
                self.create_client(ListParameters, f"{full_name}/list_parameters"),
                self.create_client(GetParameters, f"{full_name}/get_parameters"), time.monotonic())
        for full_name, (list_client, get_client, created) in list(self._parameter_requests.items()):
            if list_client.service_is_ready() and get_client.service_is_ready():
                del self._parameter_requests[full_name]

                def on_list(future, full_name=full_name, get_client=get_client):
                    if self._writer.closed or future.result() is None:
                        return
                    names = list(future.result().result.names)
                    get_client.call_async(GetParameters.Request(names=names)).add_done_callback(
                        lambda reply: self._save_parameters(full_name, names, reply))

                list_client.call_async(ListParameters.Request()).add_done_callback(on_list)
            elif time.monotonic() - created > 10.0:
                del self._parameter_requests[full_name]
                self.destroy_client(list_client)
                self.destroy_client(get_client)

    def _save_parameters(self, full_name: str, names, future) -> None:
        if self._writer.closed or future.result() is None:
            return
        values = {name: mcap_metadata.parameter_value(value) for name, value in zip(names, future.result().values)}
        with self._lock:
            if not self._writer.closed and not self._writer.failure and full_name not in self._saved_parameters:
                self._saved_parameters.add(full_name)
                try:
                    self._writer.add_metadata(mcap_metadata.PARAMETERS_PREFIX + full_name,
                                              mcap_metadata.parameters_metadata(values))
                except RecordingWriteError:
                    pass  # kept in ``failed``


_open_recorders: weakref.WeakSet[RecorderNode] = weakref.WeakSet()


@atexit.register
def _close_open_recorders() -> None:
    """A recorder left open at interpreter exit still gets its summary written."""
    for recorder in list(_open_recorders):
        try:
            recorder.close()
        except Exception:  # noqa: BLE001 - best effort at exit
            pass


def run(parameter_overrides=None, args=None, duration: float | None = None, context=None) -> Path:
    """Record until SIGINT/SIGTERM/SIGHUP (or ``duration`` seconds, or a failed write); return the
    file written.  After the first signal further ones are ignored until the file is finished."""
    from tugwar_ros.nodes.runtime import Runtime

    with Runtime(args=args, context=context) as runtime:
        recorder = runtime.add(RecorderNode(context=runtime.context, parameter_overrides=parameter_overrides or []))
        runtime.spin(until=lambda: recorder.failed, timeout=duration)
        runtime.ignore_signals()
        recorder.raise_if_failed()
        recorder.close()
        return recorder.output_path


def main(args=None) -> int:
    """``ros2 run tugwar_ros recorder --ros-args -p output:=run.mcap -p lab_file:=config/lab.yaml``."""
    from tugwar_ros.nodes.runtime import CallbackFaultError
    from tugwar_ros.signals import ignore_stop_signals

    try:
        path = run(args=args if args is not None else sys.argv)
    except TugwarInputError as error:
        print(f"recorder: error: {error}", file=sys.stderr)
        return 2
    except CallbackFaultError as error:  # a callback error that kept repeating ended the recording
        print(f"recorder: error: {error}", file=sys.stderr)
        return 1
    finally:
        ignore_stop_signals()  # the process exits now: a late signal must not turn a clean exit into -2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
