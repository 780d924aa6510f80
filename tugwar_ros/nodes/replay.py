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
from tugwar_ros.io.schema import number
from tugwar_ros.nodes.parameters import topic_name_problem
from tugwar_ros.recording import MAX_TOPICS
from tugwar_ros.recording import qos as mcap_qos
from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.recording import schema as mcap_schema
from tugwar_ros.stamps import stamp_parts

MAX_RATE = 1000.0  # playback speed factor
MAX_CLOCK_FREQUENCY = 10000.0  # Hz of /clock
MAX_DELAY = 3600.0  # s to wait for subscribers
MAX_START_OFFSET = 1e9  # s (31 years) into a recording: in ns it stays an int64
DEFAULT_DELAY = 5.0  # s: at most this long for the replayed topics to match their subscribers
ACKNOWLEDGE_TIMEOUT = 10.0  # s: at most this long, after the last message, for every reliable subscriber's ack
MAX_WAIT_SLICE = 0.1  # s: the longest sleep between messages before a stop is looked at again


def _resolved(name: str) -> str:
    """A topic name as the replay node resolves it: a relative name (rosbag2 records them so) gets '/'."""
    return name if name.startswith("/") else "/" + name


def _is_service_event(topic: mcap_reader.TopicSummary) -> bool:
    """A service-event topic as rosbag2 records it (type ``pkg/srv/Name_Event``, schema as ``.srv`` text)."""
    return "/srv/" in topic.type_name or topic.topic.endswith("/_service_event")


def _unplayable(topic: mcap_reader.TopicSummary) -> str:
    """Why this topic's messages cannot be published here ('' if they can)."""
    if _is_service_event(topic):
        return "service events are not replayed"
    if topic.message_encoding != mcap_schema.MESSAGE_ENCODING:
        return f"message encoding {topic.message_encoding!r} (only cdr is published)"
    try:
        mcap_schema.check_schema(topic.topic, topic.type_name, topic.schema_encoding, topic.schema_data)
        mcap_schema.message_class(topic.type_name)
    except TugwarInputError as error:
        return str(error).removeprefix(f"{topic.topic}: ")
    return ""


@dataclass
class ReplayStatistics:
    """What one ``play()`` did."""
    messages: int = 0
    loops: int = 0
    late_seconds: list = field(default_factory=list)  # publish time - schedule, per message (s)
    unreadable: mcap_reader.ReadDamage = field(default_factory=mcap_reader.ReadDamage)  # damaged chunks skipped
    unmatched_topics: list = field(default_factory=list)  # topics with no subscriber when playback began
    unacknowledged_topics: list = field(default_factory=list)  # reliable topics not acked by every subscriber


class ReplayNode(Node):
    """Publish a recording's messages with their original types, QoS and timing."""

    def __init__(self, path, *, rate: float = 1.0, start_offset: float = 0.0, loop: bool = False,
                 topics=None, clock_frequency: float = 0.0, queue_depth: int = 1000,
                 node_name: str = "replay", **kwargs):
        number(rate, "replay", "--rate", 0.0, MAX_RATE, low_open=True)
        number(start_offset, "replay", "--start-offset", 0.0)
        number(clock_frequency, "replay", "--clock", 0.0, MAX_CLOCK_FREQUENCY)
        self.summary = mcap_reader.read_summary(path)
        self.skipped: list[str] = []  # one line per reason a recorded topic is not replayed (run() prints them)
        recorded = self.summary.topics
        if topics:
            selected, unknown = [], []
            for name in topics:
                matches = [topic for topic in recorded if _resolved(topic.topic) == _resolved(name)]
                selected += [topic for topic in matches if topic not in selected]
                if not matches:
                    unknown.append(name)
            if unknown:
                raise TugwarInputError(f"--topics: {', '.join(unknown)} not in {self.summary.path} (recorded: "
                                       f"{', '.join(sorted(t.topic for t in recorded)) or 'none'}; a name matches "
                                       "with or without its leading /)")
            if len(selected) > MAX_TOPICS:
                raise TugwarInputError(f"--topics: {len(selected)} topics selected; allowed: at most {MAX_TOPICS}")
            for topic in selected:  # asked for by name: what cannot be played is refused, not skipped
                problem = _unplayable(topic)
                if problem:
                    raise TugwarInputError(f"--topics: {topic.topic} cannot be replayed: {problem}")
        else:
            selected, missing, over_cap = [], [], 0
            for topic in recorded:
                if len(selected) == MAX_TOPICS:  # a publisher each: the rest is neither checked nor published
                    over_cap += 1
                elif _is_service_event(topic):
                    self.skipped.append(f"skipped {topic.topic} ({topic.type_name or 'no schema'}): service events "
                                        "are not replayed")
                elif _unplayable(topic):
                    missing.append(topic)
                else:
                    selected.append(topic)
            if missing:
                shown = ", ".join(f"{topic.topic} ({topic.type_name or 'no schema'})" for topic in missing[:5])
                self.skipped.append(f"skipped {len(missing)} topic(s) whose messages cannot be published here: "
                                    f"{shown}{', ...' if len(missing) > 5 else ''} ({_unplayable(missing[0])}"
                                    f"{' and others' if len(missing) > 1 else ''})")
            if over_cap:
                self.skipped.append(f"replaying the first {MAX_TOPICS} topics; {over_cap} more are not replayed "
                                    f"(at most {MAX_TOPICS}; choose with --topics)")
            if recorded and not selected:
                raise TugwarInputError(f"{self.summary.path}: no recorded topic can be replayed; "
                                       f"{'; '.join(self.skipped)}")
        if clock_frequency > 0:  # our /clock replaces a recorded one: two clocks would fight
            selected = [topic for topic in selected if _resolved(topic.topic) != "/clock"]
        for topic in selected:
            if topic_name_problem(topic.topic) is not None:  # a name read from the file is data: one line
                raise TugwarInputError(f"{self.summary.path}: recorded topic {topic.topic[:80]!r} is not a valid "
                                       "ROS topic name; allowed: replay the others with --topics")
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
    def unmatched_topics(self) -> list[str]:
        """Replayed topics whose publisher has not yet matched every subscription the graph shows (or none)."""
        unmatched = []
        for topic, publisher in self.publishers_by_topic.items():
            matched = publisher.get_subscription_count()
            if matched == 0 or matched < self.count_subscribers(topic):
                unmatched.append(topic)
        return unmatched

    def wait_for_subscribers(self, timeout: float) -> bool:
        """Wait until every replayed topic has matched its subscribers, at most ``timeout`` s.

        A topic counts as matched when its publisher has matched at least one subscription and
        every subscription the ROS graph knows on that topic: with volatile durability a message
        published before the publisher matched a subscription never reaches it.  (A subscription
        that has not yet matched the publisher back, discovery being two-sided, gets what it missed
        by the reliable protocol's repair, which :meth:`wait_for_acknowledgement` waits for.)
        Returns True if every topic matched; ``statistics.unmatched_topics`` lists the others.
        """
        deadline = time.monotonic() + timeout
        unmatched = self.unmatched_topics()
        while unmatched and time.monotonic() < deadline and not self._stop.is_set():
            time.sleep(0.01)
            unmatched = self.unmatched_topics()
        self.statistics.unmatched_topics = unmatched
        return not unmatched

    def wait_for_acknowledgement(self, timeout: float = ACKNOWLEDGE_TIMEOUT) -> bool:
        """Wait until every subscriber of every reliable replayed topic has acknowledged every message,
        at most ``timeout`` s in all (best-effort topics count as acknowledged).

        Until then a message may still be on its way (a subscription that matched the publisher
        late asks for what it missed): leaving earlier loses the last messages.  Returns True if
        all were acknowledged; ``statistics.unacknowledged_topics`` lists the others.
        """
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        unacknowledged = []
        for topic, publisher in self.publishers_by_topic.items():
            remaining = max(deadline - time.monotonic(), 0.0)
            if not publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
                unacknowledged.append(topic)
        self.statistics.unacknowledged_topics = unacknowledged
        return not unacknowledged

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
        message.clock.sec, message.clock.nanosec = stamp_parts(int(recording_time))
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
            if step > 0.002:  # in slices: a stop (Ctrl-C, SIGTERM) is seen within one, whatever the gap
                self._stop.wait(min(step - 0.001, MAX_WAIT_SLICE))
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
            for message in mcap_reader.iter_messages(self.path, topics=self.topics, start_time=first,
                                                     damage=statistics.unreadable):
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
    parser.add_argument("--rate", type=float, default=1.0, help=f"playback speed factor, 0 < R <= {MAX_RATE:g} "
                        "(default: 1)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                        help="start this many seconds into the recording (default: 0)")
    parser.add_argument("--loop", action="store_true", help="play again from the start when done")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="replay only these topics (names as recorded, with or without the leading /)")
    parser.add_argument("--clock", type=float, default=0.0, metavar="HZ", nargs="?", const=100.0,
                        help="publish /clock at this rate (default without value: 100 Hz)")
    parser.add_argument("--delay", type=float, default=DEFAULT_DELAY, metavar="SECONDS",
                        help="before playing, wait until every replayed topic has matched its subscribers, at most "
                             f"this long (default: {DEFAULT_DELAY:g}; 0: start at once)")



def check_arguments(args) -> None:
    """One line for each bad option value (NaN, infinity, negative) before anything starts."""
    number(args.rate, "replay", "--rate", 0.0, MAX_RATE, low_open=True)
    number(args.start_offset, "replay", "--start-offset", 0.0, MAX_START_OFFSET)
    number(args.delay, "replay", "--delay", 0.0, MAX_DELAY)
    number(args.clock or 0.0, "replay", "--clock", 0.0, MAX_CLOCK_FREQUENCY)


def run(args, context=None) -> ReplayStatistics:
    """Replay as the command line asked; SIGINT, SIGTERM and SIGHUP stop it cleanly after the current
    message (further signals are ignored while it stops)."""
    from rclpy.signals import SignalHandlerOptions

    from tugwar_ros.signals import StopSignals

    check_arguments(args)
    own_context = context is None
    node = None
    with StopSignals(on_stop=lambda: node.stop() if node is not None else None) as stop:
        if own_context:
            context = rclpy.Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = ReplayNode(args.file, rate=args.rate, start_offset=args.start_offset, loop=args.loop,
                              topics=args.topics, clock_frequency=args.clock or 0.0, context=context)
            for line in node.skipped:
                print(f"replay: warning: {line}", file=sys.stderr)
            if not stop.received:
                node.wait_for_subscribers(args.delay)
            if stop.received:
                return node.statistics
            statistics = node.play()
            if not stop.received:  # complete only once every reliable subscriber has it all
                node.wait_for_acknowledgement()
            return statistics
        finally:
            stop.teardown()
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
    from tugwar_ros.signals import ignore_stop_signals

    try:
        statistics = run(args)
    except TugwarInputError as error:
        print(f"replay: error: {error}", file=sys.stderr)
        return 2
    finally:
        ignore_stop_signals()  # the process exits now: a late signal must not turn a clean exit into -2
    print(summary_line(statistics))
    return 0


def summary_line(statistics: ReplayStatistics) -> str:
    """``replayed N messages (1 pass)``, with what was unreadable or unmatched."""
    passes = f"{statistics.loops} pass{'es' if statistics.loops != 1 else ''}"
    line = f"replayed {statistics.messages} messages ({passes})"
    if statistics.unreadable:
        line += f"; {statistics.unreadable.describe()} and not replayed"
    if statistics.unmatched_topics:
        shown = ", ".join(statistics.unmatched_topics[:5]) + (", ..." if len(statistics.unmatched_topics) > 5 else "")
        line += f"; no subscriber matched {shown} before playback began"
    if statistics.unacknowledged_topics:
        topics = statistics.unacknowledged_topics
        shown = ", ".join(topics[:5]) + (", ..." if len(topics) > 5 else "")
        line += f"; not every subscriber acknowledged every message of {shown} within {ACKNOWLEDGE_TIMEOUT:g} s"
    return line


if __name__ == "__main__":
    sys.exit(main())
