"""``tugwar record``: record topics into an MCAP file until Ctrl-C/SIGTERM (or ``--duration``)."""

from __future__ import annotations

DEFAULT_QUEUE_DEPTH = 10_000  # the recorder node's default (nodes/recorder.py; here without importing rclpy)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "record", help="record topics to an MCAP file (like ros2 bag record -s mcap)",
        description="Record the graph's topics (all by default) into one MCAP file that ros2 bag and "
                    "Foxglove read; finalized on Ctrl-C and SIGTERM.")
    parser.add_argument("-o", "--output", metavar="FILE.mcap", default="",
                        help="file to write (default: runs/<date-time>.mcap)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=[], help="record only these topics")
    parser.add_argument("--regex", default="", help="record topics whose full name matches this regex")
    parser.add_argument("--exclude", default=None,
                        help="never record topics matching this regex "
                             "(default: /rosout, /parameter_events, hidden action/service topics)")
    parser.add_argument("--lab", metavar="LAB.yaml", default="",
                        help="save this lab file and its motor files in the recording (they must parse)")
    parser.add_argument("--attach", nargs="+", metavar="FILE", default=[], help="other files to save in the recording")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS", help="stop after this long")
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd", help="chunk compression")
    parser.add_argument("--chunk-seconds", type=float, default=0.5,
                        help="seconds per chunk at most: what SIGKILL or a power cut can lose (default: 0.5)")
    parser.add_argument("--queue-depth", type=int, default=DEFAULT_QUEUE_DEPTH, metavar="N",
                        help="subscription queue depth per topic (keep-last): messages a topic may have waiting "
                             "while the recorder is busy before the oldest are dropped "
                             f"(default: {DEFAULT_QUEUE_DEPTH})")
    parser.add_argument("--use-sim-time", action="store_true", help="log times from /clock")
    parser.set_defaults(func=run)


def run(args) -> int:
    from rclpy.parameter import Parameter

    from tugwar_ros.io.schema import integer, number
    from tugwar_ros.nodes.recorder import SPECS
    from tugwar_ros.nodes.recorder import run as record

    if args.duration is not None:
        number(args.duration, "tugwar record", "--duration", 0.0, low_open=True)
    chunk, depth = (next(s for s in SPECS if s.name == name) for name in ("chunk_seconds", "queue_depth"))
    number(args.chunk_seconds, "tugwar record", "--chunk-seconds", chunk.low, chunk.high)  # the node's own bounds
    integer(args.queue_depth, "tugwar record", "--queue-depth", int(depth.low), int(depth.high))
    check_topic_names(args.topics)
    check_topic_regex(args.regex, "--regex")
    if args.exclude is not None:
        check_topic_regex(args.exclude, "--exclude")
    overrides = [Parameter("output", value=args.output), Parameter("topic_regex", value=args.regex),
                 Parameter("lab_file", value=args.lab), Parameter("compression", value=args.compression),
                 Parameter("chunk_seconds", value=float(args.chunk_seconds)),
                 Parameter("queue_depth", value=int(args.queue_depth)),
                 Parameter("use_sim_time", value=bool(args.use_sim_time))]
    if args.topics:
        overrides.append(Parameter("topics", value=list(args.topics)))
    if args.attach:
        overrides.append(Parameter("metadata_files", value=list(args.attach)))
    if args.exclude is not None:
        overrides.append(Parameter("exclude_regex", value=args.exclude))
    path = record(parameter_overrides=overrides, duration=args.duration)
    print(path)
    return 0


def check_topic_names(topics) -> None:
    """One line for the first topic name ROS would refuse (``bad topic!!``)."""
    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.nodes.parameters import topic_name_problem

    for topic in topics:
        reason = topic_name_problem(topic)
        if reason is not None:
            raise TugwarInputError(f"--topics: {topic[:80]!r} is not a valid ROS topic name ({reason})")


def check_topic_regex(pattern: str, option: str) -> None:
    """One line for a regex Python's ``re`` does not compile (``(``), before the recorder starts."""
    import re

    from tugwar_ros.errors import TugwarInputError

    try:
        re.compile(pattern)
    except re.error as error:
        raise TugwarInputError(f"{option} {pattern[:80]!r}: not a regular expression ({error}); allowed: a Python "
                               "regular expression matched against full topic names, e.g. '/swimmers/.*'") from None
