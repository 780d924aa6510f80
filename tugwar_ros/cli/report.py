"""``tugwar report FILE.mcap [--out DIR]``: summary, plots and an HTML page of a recording."""

from __future__ import annotations


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="summarize a recording: topics, motors, frequency timeline (PNG + HTML)",
        description="Summarize a recording like `ros2 bag info`, then the experiment: per motor its trajectory, "
                    "goal and final error, and the frequency timeline with each motor's band shaded. Writes "
                    "summary.json, PNG plots and index.html. The file is streamed, never loaded whole.")
    parser.add_argument("file", metavar="FILE.mcap", help="recording")
    parser.add_argument("--out", metavar="DIR", help="output directory (default: <FILE>_report next to the file)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from tugwar_ros.cli.output import check_output_directory
    from tugwar_ros.recording.reader import read_summary
    from tugwar_ros.report import build_report
    from tugwar_ros.report.bands import format_bands
    from tugwar_ros.report.selector import selector_line
    from tugwar_ros.report.summary import summary_text

    recording = Path(args.file)
    # the default: <FILE>_report next to the file (build_report's own); a file without a name is refused there
    out = Path(args.out) if args.out else recording.with_name(recording.stem + "_report") if recording.name else None
    if args.out is not None:  # before the recording is read
        check_output_directory(args.out, "--out")
    else:
        check_output_directory(out, "the report directory (no --out given)")
    result = build_report(args.file, args.out)
    print(summary_text(read_summary(args.file)))
    for name, motor in result["motors"].items():
        error = motor["final_error_m"]
        print(
            f"motor {name}: {motor['samples']} poses, final error "
            f"{'n/a' if error is None else f'{error * 1e6:.2f} um'}, band {format_bands(result['bands_hz'].get(name))}"
        )
    print(selector_line(result["selector"]))
    print(result["verdict"])
    print(f"report: {out / 'index.html'}")
    return 0
