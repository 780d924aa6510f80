"""Benchmark: the whole ``tugwar montecarlo`` command, serially and with ``--workers 2``, as a user runs it.

Issue 28's goal: ``--workers 2`` at least 1.6x faster than the serial command, whole process timed,
for jobs of 10 s or more serially on two cores; below the size where workers cannot pay, the command
says so in one line and solves serially (no cluster that makes it slower).

Every size runs as separate processes, serial and ``--workers 2`` in turn (S W S W ...), and the ratio
is taken pair by pair (pairing keeps it meaningful when the machine's speed drifts); the median over
the pairs is quoted.  Every run's output must be the same bytes as the first serial run's.

The sweep: ``tugwar montecarlo MOTOR --count K --error 0.05 --seed 5 --range 0.2 12 120`` for
K = 100, 200, 400, plus K = 20, which is too small for workers to pay: its line must say so (and
its time is then the serial one).  MOTOR is fig6 (shipped, three helices; the issue's ``d2`` is not
shipped).  Its serial times on the current coupled model are of the issue's sizes (8 / 14.5 / 26 s):
about 9.5 s of CPU for K = 100 on the loaded machine.

The load average is printed at the start and the end: other programs on the machine take cores,
and the ratio only means what it says on a quiet one.

Usage: python bench/bench_sweeps.py [--pairs 3] [--motor fig6] [--counts 100,200,400] [--small 20]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time

from limits import check_int

GOAL_RATIO, GOAL_SERIAL_SECONDS = 1.6, 10.0  # issue 28: >= 1.6x for jobs of >= 10 s serially
MAX_PAIRS, MAX_COUNT = 20, 100_000


def command(motor: str, count: int, workers: int | None) -> list[str]:
    """The command as a user types it: the ``tugwar`` executable next to this Python, else on PATH."""
    beside = os.path.join(os.path.dirname(sys.executable), "tugwar")
    tugwar = beside if os.access(beside, os.X_OK) else shutil.which("tugwar") or "tugwar"
    argv = [tugwar, "montecarlo", motor, "--count", str(count), "--error",
            "0.05", "--seed", "5", "--range", "0.2", "12", "120"]
    return argv + (["--workers", str(workers)] if workers else [])


def timed(argv: list[str]) -> tuple[float, bytes, str]:
    """Wall seconds of the whole process, its stdout and its stderr."""
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, timeout=1800)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"bench_sweeps: {' '.join(argv[1:])} failed (exit {done.returncode}):\n{done.stderr.decode()[-2000:]}")
    return seconds, done.stdout, done.stderr.decode()


def load() -> str:
    return "load average " + ", ".join(f"{value:.2f}" for value in os.getloadavg()) + f" on {os.cpu_count()} cores"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=3, help="serial/--workers 2 pairs per size (default 3)")
    parser.add_argument("--motor", default="fig6", help="shipped motor name or motor file (default fig6)")
    parser.add_argument("--counts", default="100,200,400", help="realizations per size (default 100,200,400)")
    parser.add_argument("--small", type=int, default=20, help="a count too small to pay (default 20; 0: skip)")
    args = parser.parse_args()
    check_int(parser, "--pairs", args.pairs, 1, MAX_PAIRS)
    check_int(parser, "--small", args.small, 0, MAX_COUNT)
    try:
        counts = [int(text) for text in args.counts.split(",")]
    except ValueError:
        parser.error(f"--counts {args.counts}: allowed comma-separated integers 1 .. {MAX_COUNT}")
    for count in counts:
        check_int(parser, "--counts", count, 1, MAX_COUNT)

    print(f"tugwar montecarlo {args.motor} --count K --error 0.05 --seed 5 --range 0.2 12 120, whole commands: "
          f"serial vs --workers 2, {args.pairs} pair(s) each; {load()}")
    if args.small:
        serial, reference, _ = timed(command(args.motor, args.small, None))
        workers, output, err = timed(command(args.motor, args.small, 2))
        said = [line for line in err.splitlines() if line.startswith("tugwar: --workers 2:")]
        print(f"  K = {args.small:4d} (too small to pay): serial {serial:6.2f} s, --workers 2 {workers:6.2f} s "
              f"({'same bytes' if output == reference else 'DIFFERENT bytes'}); "
              f"{'said: ' + said[0] if said else 'NOT SAID: a cluster was started'}")
    verdicts = []
    for count in counts:
        serial_times, worker_times, same = [], [], True
        reference = None
        for _ in range(args.pairs):
            seconds, output, _ = timed(command(args.motor, count, None))
            reference = output if reference is None else reference
            serial_times.append(seconds)
            same &= output == reference
            seconds, output, err = timed(command(args.motor, count, 2))
            worker_times.append(seconds)
            same &= output == reference
        ratios = [s / w for s, w in zip(serial_times, worker_times)]
        ratio, serial = statistics.median(ratios), statistics.median(serial_times)
        counted = serial >= GOAL_SERIAL_SECONDS
        if counted:
            verdicts.append(ratio >= GOAL_RATIO)
        print(f"  K = {count:4d}: serial {serial:6.2f} s, --workers 2 {statistics.median(worker_times):6.2f} s "
              f"(medians); serial / --workers 2 pair by pair: {' '.join(f'{r:.2f}' for r in ratios)} -> "
              f"{ratio:.2f}x ({'same bytes' if same else 'DIFFERENT bytes'})"
              + ("" if counted else f"  [serial < {GOAL_SERIAL_SECONDS:g} s: not in the goal]"))
    print(f"  {load()}")
    goal = "meets" if verdicts and all(verdicts) else ("MISSES" if verdicts else "no size of >= 10 s serially")
    print(f"  goal (>= {GOAL_RATIO}x for jobs of >= {GOAL_SERIAL_SECONDS:g} s serially): {goal}")


if __name__ == "__main__":
    main()
