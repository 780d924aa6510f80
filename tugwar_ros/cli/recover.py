"""``tugwar recover IN OUT``: rewrite a truncated or damaged recording into a valid MCAP file."""

from __future__ import annotations


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "recover", help="rewrite a truncated/damaged recording into a valid one",
        description="Copy every schema, channel, metadata record, attachment and every message of every intact "
                    "chunk of IN (for example a recording whose recorder was killed) into a new, complete, "
                    "indexed MCAP file OUT. Damaged records are skipped: the scan resynchronizes at the next "
                    "readable record (chunks and attachments checked by CRC) and says how much it skipped.")
    parser.add_argument("input", metavar="IN.mcap", help="damaged or unfinished recording")
    parser.add_argument("output", metavar="OUT.mcap", help="file to write (a new file; never IN)")
    parser.add_argument("--force", action="store_true", help="replace OUT if it is an existing regular file")
    parser.set_defaults(func=run)


def run(args) -> int:
    """SIGINT, SIGTERM and SIGHUP stop it between records: OUT is not written, no temporary file is
    left, one line says so, and the exit status is 128 + the signal number."""
    import sys

    from tugwar_ros.cli.output import check_not_shipped
    from tugwar_ros.recording.recover import RecoveryStopped, recover
    from tugwar_ros.signals import StopSignals

    check_not_shipped(args.output, "OUT")  # recover checks the rest of OUT itself, before it reads IN
    with StopSignals() as stop:
        try:
            report = recover(args.input, args.output, force=args.force, should_stop=lambda: stop.received)
        except RecoveryStopped:
            stop.teardown()
            print(f"tugwar recover: stopped by {stop.name}; {args.output} was not written", file=sys.stderr)
            return stop.exit_status
    print(f"recovered {report.messages} messages in {report.chunks} chunks on {report.channels} channels, "
          f"{report.metadata} metadata records and {report.attachments} attachments into {args.output}; "
          f"{report.state()}{report.damage()}")
    return 0
