"""``tugwar record``: record topics into an MCAP file until Ctrl-C/SIGTERM (or ``--duration``)."""

from __future__ import annotations


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "record", help="record topics to an MCAP file (like ros2 bag record -s mcap)",
        description="Record the graph's topics (all by default) into one MCAP file that ros2 bag and "
                    "Foxglove read; finalized on Ctrl-C and SIGTERM.")
    parser.add_argument("-o", "--output", metavar="FILE.mcap", default="",
                        help="file to write (default: runs/<date-time>.mcap)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", default=[], help="record only these topics")
    parser.add_argument("--regex", default="", help="record topics whose full name matches this regex")
    parser.add_argument("--exclude", default=None, help="never record topics matching this regex "
                                                         "(default: /rosout, /parameter_events, hidden action/service topics)")
    parser.add_argument("--lab", metavar="LAB.yaml", default="", help="save this lab file and its motor files in the recording")
    parser.add_argument("--attach", nargs="+", metavar="FILE", default=[], help="other files to save in the recording")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS", help="stop after this long")
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd", help="chunk compression")
    parser.add_argument("--chunk-seconds", type=float, default=0.5, help="seconds per chunk at most (default: 0.5)")
    parser.add_argument("--use-sim-time", action="store_true", help="log times from /clock")
    parser.set_defaults(func=run)


def run(args) -> int:
    from rclpy.parameter import Parameter

    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.nodes.recorder import run as record

    if args.duration is not None and not args.duration > 0:
        raise TugwarInputError(f"--duration = {args.duration}; allowed: > 0")
    overrides = [Parameter("output", value=args.output), Parameter("topic_regex", value=args.regex),
                 Parameter("lab_file", value=args.lab), Parameter("compression", value=args.compression),
                 Parameter("chunk_seconds", value=float(args.chunk_seconds)),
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
