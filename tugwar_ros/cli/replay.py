"""``tugwar replay FILE.mcap``: republish a recording like ``ros2 bag play``."""

from __future__ import annotations


def register(subparsers) -> None:
    from tugwar_ros.nodes.replay import add_arguments

    parser = subparsers.add_parser(
        "replay", help="republish a recording (types, QoS, timing, raw bytes)",
        description="Republish a recording's messages with their original types, the QoS their publishers "
                    "offered and their recorded timing, the serialized bytes unchanged.")
    add_arguments(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from tugwar_ros.nodes.replay import run as replay
    from tugwar_ros.nodes.replay import summary_line

    statistics = replay(args)
    print(summary_line(statistics))
    return 0
