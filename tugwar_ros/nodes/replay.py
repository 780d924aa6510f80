"""``replay``: republish a recording like ``ros2 bag play`` (``tugwar replay FILE.mcap``).

Each recorded topic gets a publisher of its original type with the QoS the original publishers
offered (``offered_qos_profiles``, adapted as rosbag2 does), and every message's serialized bytes
are published unchanged at its recorded log time, scaled by ``rate``, from ``start_offset``
seconds into the recording; optionally in a loop, for some topics only, and with ``/clock``
published at ``clock_frequency`` Hz so that ``use_sim_time`` subscribers follow the recording.
Messages are streamed from the file, never loaded whole.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.node import Node

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.recording import qos as mcap_qos
from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.recording import schema as mcap_schema


@dataclass
class ReplayStatistics:
    """What one ``play()`` did."""
    messages: int = 0
    loops: int = 0
    late_seconds: list = field(default_factory=list)  # publish time - schedule, per message (s)


class ReplayNode(Node):
    """Publish a recording's messages with their original types, QoS and timing."""

    def __init__(self, path, *, rate: float = 1.0, start_offset: float = 0.0, loop: bool = False,
                 topics=None, clock_frequency: float = 0.0, queue_depth: int = 1000,
                 node_name: str = "replay", **kwargs):
        if not rate > 0:
            raise TugwarInputError(f"--rate = {rate}; allowed: > 0")
        if start_offset < 0:
            raise TugwarInputError(f"--start-offset = {start_offset}; allowed: >= 0")
        if clock_frequency < 0:
            raise TugwarInputError(f"--clock = {clock_frequency}; allowed: >= 0 Hz (0: no /clock)")
        self.summary = mcap_reader.read_summary(path)
        recorded = {topic.topic: topic for topic in self.summary.topics}
        if topics:
            topics = [name if name.startswith("/") else "/" + name for name in topics]
            unknown = [name for name in topics if name not in recorded]
            if unknown:
                raise TugwarInputError(f"--topics: {', '.join(unknown)} not in {self.summary.path} "
                                       f"(recorded: {', '.join(sorted(recorded)) or 'none'})")
            selected = [recorded[name] for name in topics]
        else:
            selected = list(recorded.values())
        if clock_frequency > 0:  # our /clock replaces a recorded one: two clocks would fight
            selected = [topic for topic in selected if topic.topic != "/clock"]
        for topic in selected:
            if topic.message_encoding != mcap_schema.MESSAGE_ENCODING:
                raise TugwarInputError(f"{topic.topic}: message encoding {topic.message_encoding!r} cannot be "
                                       f"published (only cdr)")
            mcap_schema.check_schema(topic.topic, topic.type_name, topic.schema_encoding, topic.schema_data)
            mcap_schema.message_class(topic.type_name)
        super().__init__(node_name, **kwargs)
        self.path = self.summary.path
        self.rate = float(rate)
        self.start_offset = float(start_offset)
        self.loop = bool(loop)
        self.clock_frequency = float(clock_frequency)
        self.topics = [topic.topic for topic in selected]
        self.publishers_by_topic = {}
        for topic in selected:
            profile = mcap_qos.playback_profile(mcap_qos.parse_profiles(topic.offered_qos_profiles), queue_depth)
            self.publishers_by_topic[topic.topic] = self.create_publisher(
                mcap_schema.message_class(topic.type_name), topic.topic, profile)
        self._clock_publisher = None
        if self.clock_frequency > 0:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock

            self._clock_type = Clock
            self._clock_publisher = self.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        self._stop = threading.Event()
        self._thread = None
        self.statistics = ReplayStatistics()

    # -- control ---------------------------------------------------------------------------------
    def wait_for_subscribers(self, timeout: float) -> bool:
        """Wait until every publisher has a matched subscription (or ``timeout`` s); True if all did."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(publisher.get_subscription_count() > 0 for publisher in self.publishers_by_topic.values()):
                return True
            time.sleep(0.01)
        return all(publisher.get_subscription_count() > 0 for publisher in self.publishers_by_topic.values())

    def stop(self) -> None:
        """Ask a running ``play()`` to return after the current message."""
        self._stop.set()

    def start(self) -> threading.Thread:
        """``play()`` in a background thread (for use next to an executor)."""
        self._thread = threading.Thread(target=self.play, name="tugwar-replay", daemon=True)
        self._thread.start()
        return self._thread

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    # -- playback --------------------------------------------------------------------------------
    def _publish_clock(self, recording_time: int) -> None:
        message = self._clock_type()
        message.clock.sec, message.clock.nanosec = divmod(int(recording_time), 1_000_000_000)
        self._clock_publisher.publish(message)

    def _wait_until(self, due: float, wall_start: float, first: int, state: dict) -> None:
        """Sleep until monotonic ``due``, publishing /clock ticks meanwhile."""
        period = 1.0 / self.clock_frequency if self._clock_publisher else None
        while not self._stop.is_set():
            if not self.context.ok():
                self._stop.set()
                return
            now = time.monotonic()
            if period is not None and now >= state["next_clock"]:
                self._publish_clock(first + int((now - wall_start) * self.rate * 1e9))
                state["next_clock"] = now + period
            remaining = due - now
            if remaining <= 0:
                return
            step = remaining if period is None else min(remaining, max(state["next_clock"] - now, 0.0))
            if step > 0.002:
                time.sleep(step - 0.001)
            elif step > 0:
                time.sleep(0)  # the last millisecond: yield, do not oversleep

    def play(self) -> ReplayStatistics:
        """Publish the recording (blocking); loops until ``stop()`` when ``loop`` is set."""
        statistics = self.statistics
        first = self.summary.start_time + int(self.start_offset * 1e9)
        if first > self.summary.end_time and self.summary.message_count:
            raise TugwarInputError(f"--start-offset = {self.start_offset} s is past the end of the recording "
                                   f"({self.summary.duration_seconds:.3f} s)")
        publishers = self.publishers_by_topic
        while not self._stop.is_set():
            wall_start = None
            for message in mcap_reader.iter_messages(self.path, topics=self.topics, start_time=first):
                if wall_start is None:  # the clock starts when the first message is in hand
                    wall_start = time.monotonic()
                    state = {"next_clock": wall_start}
                due = wall_start + (message.log_time - first) / 1e9 / self.rate
                self._wait_until(due, wall_start, first, state)
                if self._stop.is_set():
                    break
                publishers[message.topic].publish(message.data)
                statistics.late_seconds.append(time.monotonic() - due)
                statistics.messages += 1
            statistics.loops += 1
            if not self.loop:
                break
        return statistics


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``tugwar replay`` and of the ``replay`` executable."""
    parser.add_argument("file", metavar="FILE.mcap", help="recording to replay")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default: 1)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                        help="start this many seconds into the recording (default: 0)")
    parser.add_argument("--loop", action="store_true", help="play again from the start when done")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics (names as recorded; a missing leading / is added)")
    parser.add_argument("--clock", type=float, default=0.0, metavar="HZ", nargs="?", const=100.0,
                        help="publish /clock at this rate (default without value: 100 Hz)")
    parser.add_argument("--delay", type=float, default=0.5, metavar="SECONDS",
                        help="wait up to this long for every topic to have a subscriber before playing (default: 0.5)")


def run(args, context=None) -> ReplayStatistics:
    """Replay as the command line asked; SIGINT and SIGTERM stop it cleanly after the current message."""
    import signal

    from rclpy.signals import SignalHandlerOptions

    own_context = context is None
    if own_context:
        context = rclpy.Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    previous = {}
    try:
        node = ReplayNode(args.file, rate=args.rate, start_offset=args.start_offset, loop=args.loop,
                          topics=args.topics, clock_frequency=args.clock or 0.0, context=context)
        if threading.current_thread() is threading.main_thread():
            previous = {sig: signal.signal(sig, lambda signum, frame: node.stop())
                        for sig in (signal.SIGINT, signal.SIGTERM)}
        node.wait_for_subscribers(max(args.delay, 0.0))
        return node.play()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        if own_context:
            context.try_shutdown()


def main(argv=None) -> int:
    """``ros2 run tugwar_ros replay FILE.mcap [--rate R] [--start-offset S] [--loop] [--topics ...]``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        statistics = run(args)
    except TugwarInputError as error:
        print(f"replay: error: {error}", file=sys.stderr)
        return 2
    print(f"replayed {statistics.messages} messages ({statistics.loops} pass{'es' if statistics.loops != 1 else ''})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
