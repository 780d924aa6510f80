"""``live_view``: watch a running lab in Foxglove, with no foxglove_bridge or RViz installed.

The node scans the ROS graph every ``discovery_period``, subscribes raw to each topic that has a
publisher (QoS adapted to the publishers' offers, as the recorder does) and forwards the CDR bytes
unchanged to a Foxglove WebSocket server (:class:`tugwar_ros.live.LiveServer`, loopback by default)
with the topic's ``ros2msg`` schema.  Connect Foxglove to ``ws://localhost:8765``::

    ros2 run tugwar_ros live_view                      # next to the lab's nodes
    ros2 run tugwar_ros live_view --ros-args -p port:=8766 -p use_sim_time:=true
    tugwar lab --live                                  # the same node inside the lab's process

Messages are stamped with the node's ROS clock (sim time with ``use_sim_time``; in sim time,
messages that arrive before the first ``/clock`` are not forwarded).
"""

from __future__ import annotations

import re

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.live import DEFAULT_HOST, DEFAULT_PORT, MAX_TOPICS, LiveServer
from tugwar_ros.nodes import parameters as params
from tugwar_ros.nodes.parameters import Spec
from tugwar_ros.recording import qos as mcap_qos

DEFAULT_EXCLUDE = r"/rosout|/parameter_events|.*/_action/.*|.*/_service_event"
QUEUE_DEPTH = 10  # per subscription: a live view shows the newest, it need not keep every burst

SPECS = (
    Spec("host", DEFAULT_HOST, "address the WebSocket server listens on (127.0.0.1: this machine only)",
         read_only=True, nonempty=True),
    Spec("port", DEFAULT_PORT, "TCP port of the WebSocket server; 0: any free port (logged)", 0, 65535,
         read_only=True),
    Spec("exclude_regex", DEFAULT_EXCLUDE, "never forward topics whose full name matches this regex",
         read_only=True, constraint="a Python regular expression"),
    Spec("discovery_period", 0.5, "seconds between graph scans for new topics, s (wall)", 0.05, 60.0,
         read_only=True),
    Spec("max_topics", MAX_TOPICS, "topics forwarded at most", 1, 10000, read_only=True),
)


class LiveViewNode(Node):
    """Forward every topic of the graph to a Foxglove WebSocket server (see the module docstring)."""

    def __init__(self, node_name: str = "live_view", **kwargs):
        super().__init__(node_name, **kwargs)
        params.declare(self, SPECS)
        params.guard_start_only(self)
        self.config = params.values(self, SPECS)
        try:
            self._exclude = re.compile(self.config["exclude_regex"])
        except re.error as error:
            raise TugwarInputError(f"{node_name}: parameter exclude_regex = {self.config['exclude_regex']!r}: "
                                   f"{error}; allowed: a Python regular expression") from None
        self.server = LiveServer(self.config["host"], self.config["port"], max_topics=self.config["max_topics"])
        self._subscriptions_by_topic: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.before_clock = 0  # messages not forwarded: they arrived in sim time before the first /clock
        self.get_logger().info(f"live view on {self.server.url} (Foxglove: open connection, Foxglove WebSocket)")
        self._discover()
        self._timer = self.create_timer(self.config["discovery_period"], self._discover,
                                        clock=self._wall_clock())

    def _wall_clock(self):
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.STEADY_TIME)

    @property
    def topics(self) -> list[str]:
        return list(self._subscriptions_by_topic)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscriptions_by_topic or topic in self._skipped or self._exclude.fullmatch(topic):
                continue
            publishers = [info for info in self.get_publishers_info_by_topic(topic)
                          if not (info.node_name == self.get_name() and info.node_namespace == self.get_namespace())]
            if not publishers:
                continue
            if len(types) != 1:
                self._skip(topic, f"it has several types {types}")
                continue
            try:
                from tugwar_ros.recording.schema import message_class

                message_type = message_class(types[0])
                latched = any(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in publishers)
                if not self.server.add_topic(topic, types[0], latched=latched):
                    self._skip(topic, f"the live view forwards {self.server.max_topics} topics at most (max_topics)")
                    continue
            except TugwarInputError as error:
                self._skip(topic, str(error))
                continue
            profile = mcap_qos.subscription_profile([info.qos_profile for info in publishers], QUEUE_DEPTH)
            self._subscriptions_by_topic[topic] = self.create_subscription(
                message_type, topic, lambda data, topic=topic: self._forward(topic, data), profile, raw=True)
            self.get_logger().info(f"forwarding {topic} [{types[0]}]")

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not forwarding {topic}: {reason}")

    def _forward(self, topic: str, data: bytes) -> None:
        server = self.server
        if server is None:
            return
        now = self.get_clock().now().nanoseconds
        if now == 0:  # sim time before the first /clock: no time to show it at
            self.before_clock += 1
            return
        server.forward(topic, data, now)

    def destroy_node(self):
        server = getattr(self, "server", None)
        if server is not None:
            self.server = None
            server.close()
        return super().destroy_node()


def live_view_factory(port: int, host: str = DEFAULT_HOST):
    """The ``extra_nodes`` hook of ``tugwar lab``'s ``build_lab_nodes``: a live view in sim time."""

    def make(context, sim_parameters):
        overrides = params.overrides({**sim_parameters, "port": int(port), "host": host})
        return LiveViewNode(context=context, parameter_overrides=overrides)

    return make


def main(args=None) -> int:
    from tugwar_ros.nodes.runtime import run_node

    return run_node(LiveViewNode, "live_view", args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
