"""``tugwar figures``: regenerate the paper's Figs. 3-8 as PNG, with the CSV behind each one."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from tugwar_ros.cli.arguments import add_cluster_options, cluster_profile
from tugwar_ros.errors import TugwarInputError


def register(subparsers) -> None:
    from tugwar_ros.figures import FIGURE_NUMBERS

    numbers = ", ".join(str(number) for number in FIGURE_NUMBERS)
    parser = subparsers.add_parser(
        "figures", help="regenerate the paper's Figs. 3-8 (PNG + CSV)",
        description="Regenerate the paper's Figs. 3-8: the coupled model (Eq 18, numerics) against the "
                    "decoupled one (Eq 31, analytic), the transition points (Eqs 28, 32), the crossover "
                    "(Eq 37), the Fig. 7 designs and the Fig. 8 fabrication-error Monte Carlo. Writes "
                    "figN.png and figN.csv (one column per curve) per figure, and figN_points.csv for "
                    "the marked points of Figs. 5-7, then lists the files on stdout.")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory to write into (created if missing)")
    parser.add_argument("--only", metavar="N,N,...",
                        help=f"regenerate only these figures, comma-separated (from {numbers}; default: all)")
    add_cluster_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from tugwar_ros.cli.output import check_output_directory
    from tugwar_ros.figures import FIGURE_NUMBERS, compute_figure, parse_selection, write_figure

    check_output_directory(args.out, "--out")  # before any figure is computed
    numbers = parse_selection(args.only) if args.only is not None else FIGURE_NUMBERS
    directory = Path(args.out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise TugwarInputError(f"--out {args.out}: not a directory; allowed: a directory path") from None
    except OSError as error:
        raise TugwarInputError(f"--out {args.out}: cannot create it ({error.strerror or error})") from None

    written = []
    start = time.perf_counter()
    # each figure is one batched model call (on a cluster: in chunks, with a bar of their own
    # under this one), so the bar advances a figure at a time
    with tqdm(total=len(numbers), unit="figure", file=sys.stderr, disable=not sys.stderr.isatty()) as bar, \
            cluster_profile(args) as solve:
        for number in numbers:
            bar.set_description(f"Fig. {number}")
            data = compute_figure(number, profile=solve)
            if data.unconverged:
                tqdm.write(f"tugwar figures: warning: Fig. {number}: {data.unconverged} of {data.error.size} "
                           f"coupled averages missed the tolerance {data.spec.tolerance:g}", file=sys.stderr)
            try:
                written += write_figure(data, directory)
            except OSError as error:
                raise TugwarInputError(f"--out {args.out}: cannot write Fig. {number} "
                                       f"({error.strerror or error})") from None
            bar.update()
    for path in written:
        print(path)
    print(f"tugwar figures: {len(numbers)} figure(s), {len(written)} files in {time.perf_counter() - start:.1f} s",
          file=sys.stderr)
    return 0
