"""Benchmark: a sweep in chunks on a local dask cluster, 2 workers against 1, same run.

The sweep: a seeded random motor family (``tugwar_ros.model.reference.random_family``: 2-4 helices;
pitch 0.3-1.2 rad, turns 1-16, radius 0.3-2, magnetization 0.3-15 drawn log-uniformly, so weak
helices are common; random chirality),
each motor at FREQUENCIES evenly spaced nondimensional frequencies up to 1.5 x its own top
step-out frequency (Eq 28), coupled model.  Every motor's grid is cut by
``tugwar_ros.sweeps.plan_chunks``; all chunks of all motors go to the cluster at once.

Prints, all measured in this run:
  - serial: the cases without a cluster, one velocity_profile call per motor (the bytes every
    cluster run must reproduce);
  - the same chunks on a local cluster of 1 worker and of 2 workers (cluster start-up reported
    apart), whether each gives the serial bytes, how many cores the workers kept busy on average
    (their CPU seconds over the wall time), the speed-up of 2 workers over 1, and the ratio of
    their CPU seconds (what splitting the sweep itself costs).

Usage: python bench/bench_sweeps.py [--motors 60] [--frequencies 120] [--chunk-cases 128] [--tolerance 1e-3]
       [--seed 4]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import psutil
from limits import check_float, check_int, check_seed

from tugwar_ros.model import motor_coefficients, velocity_profile
from tugwar_ros.model.reference import random_family  # the family bench_model.py and the tests use
from tugwar_ros.sweeps import DaskRunner, open_cluster, plan_chunks, select_rows

MAX_MOTORS, MAX_FREQUENCIES, MAX_CHUNK_CASES = 1000, 10_000, 1_000_000  # what one run may ask for


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motors", type=int, default=60, help="motors in the family (default 60)")
    parser.add_argument("--frequencies", type=int, default=120, help="frequencies per motor (default 120)")
    parser.add_argument("--chunk-cases", type=int, default=128, help="cases per chunk (default 128)")
    parser.add_argument("--tolerance", type=float, default=1e-3, help="coupled model tolerance (default 1e-3)")
    parser.add_argument("--seed", type=int, default=4, help="seed of the random motors (default 4)")
    args = parser.parse_args()
    check_int(parser, "--motors", args.motors, 1, MAX_MOTORS)
    check_int(parser, "--frequencies", args.frequencies, 1, MAX_FREQUENCIES)
    check_int(parser, "--chunk-cases", args.chunk_cases, 1, MAX_CHUNK_CASES)
    check_float(parser, "--tolerance", args.tolerance, 0.0, 1.0, low_open=True)
    check_seed(parser, "--seed", args.seed)

    motors = random_family(args.motors, np.random.default_rng(args.seed))
    coefficients = motor_coefficients(motors)
    top = np.where(coefficients.mask, coefficients.critical_frequencies, 0.0).max(axis=1)
    fractions = np.linspace(1.5 / args.frequencies, 1.5, args.frequencies)
    solver = {"tolerance": args.tolerance}
    problems, tasks, placed = [], [], []  # placed: (motor, chunk) of each task
    for row in range(len(motors)):
        one = select_rows(coefficients, np.array([row]))
        frequencies = fractions * top[row]
        problems.append((one, frequencies))
        for chunk in plan_chunks(1, frequencies.size, args.chunk_cases):
            tasks.append((one, frequencies[chunk.columns], "coupled", solver))
            placed.append((row, chunk))

    def table(answers) -> bytes:
        """The chunks' answers put back in place: velocity, error, converged of every motor."""
        parts = [np.zeros((len(motors), args.frequencies)), np.zeros((len(motors), args.frequencies)),
                 np.zeros((len(motors), args.frequencies), dtype=bool)]
        for (row, chunk), answer in zip(placed, answers, strict=True):
            for part, value in zip(parts, answer):
                part[row, chunk.columns] = value[0]
        return b"".join(part.tobytes() for part in parts)

    cases = len(motors) * args.frequencies
    print(f"random family (seed {args.seed}): {len(motors)} motors, "
          f"{sum(m.helix_count for m in motors)} helices, top step-out frequencies "
          f"{top.min():.2f}..{top.max():.2f}; {args.frequencies} frequencies each up to 1.5 x its top "
          f"= {cases} cases in {len(tasks)} chunks of <= {args.chunk_cases}, coupled model, "
          f"tolerance {args.tolerance:g}")

    start = time.perf_counter()
    whole = [velocity_profile(one, frequencies, **solver) for one, frequencies in problems]
    serial_time = time.perf_counter() - start
    reference = b"".join(np.vstack([getattr(profile, name) for profile in whole]).tobytes()
                         for name in ("velocity", "error", "converged"))
    print(f"  serial, no cluster (one velocity_profile call per motor): {serial_time:8.2f} s")

    times, cpu = {}, {}
    for workers in (1, 2):
        start = time.perf_counter()
        with open_cluster(workers=workers) as client:
            processes = [psutil.Process(pid) for pid in client.run(os.getpid).values()]
            cpu_before = sum(busy(process) for process in processes)
            ready = time.perf_counter()
            answers = DaskRunner(client, progress=False)(tasks)
            times[workers] = time.perf_counter() - ready
            cpu[workers] = sum(busy(process) for process in processes) - cpu_before
            cores = cpu[workers] / times[workers]
        closed = time.perf_counter()
        same = "same bytes as serial" if table(answers) == reference else "DIFFERENT bytes from serial"
        print(f"  local cluster, {workers} worker{'s' if workers > 1 else ' '}:                          "
              f"{times[workers]:8.2f} s  ({same}; workers' CPU {cpu[workers]:.1f} s, {cores:.2f} cores busy; "
              f"start-up {ready - start:.1f} s, shut-down {closed - ready - times[workers]:.1f} s)")
        if workers == 2 and cores < 1.6:
            print("  note: the 2 workers kept fewer than 1.6 cores busy: other programs held the CPU (Linux "
                  "shares it per session, sched_autogroup, so more processes in this one get no more of it), "
                  "or a long chunk ran alone at the end")
    speed_up = times[1] / times[2]
    print(f"  speed-up of 2 workers over 1: {speed_up:.2f}x (serial / 2 workers: {serial_time / times[2]:.2f}x)")
    print(f"  CPU seconds of 2 workers over 1: {cpu[2] / cpu[1]:.2f} (1.00: splitting the sweep costs no extra work)")
    print(f"  goal (>= 1.6x): {'meets' if speed_up >= 1.6 else 'MISSES'}")


def busy(process) -> float:
    """CPU seconds a process has used so far."""
    times = process.cpu_times()
    return times.user + times.system

if __name__ == "__main__":
    main()
