"""Benchmark: the Fig. 8 protocol with the batched coupled model, against scipy one case at a time.

Prints, all measured in this run:
  - the batch: K realizations x F frequencies over 0 < f <= 30, coupled model (Eq 18);
  - the naive way: scipy solve_ivp (RK45, rtol 1e-6) one case at a time, on a sample, and the
    speed-up of the batch per case;
  - the decoupled closed form (Eq 31) on the same batch, the floor;
  - the batch's max and median error against a tight reference on a sample (DOP853, rtol 1e-9,
    a long bump-weighted window).

Usage: python bench/bench_model.py [--count 100] [--frequencies 200] [--sample 12] [--seed 8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.io.paths import motor_directory
from tugwar_ros.model import compute_coefficients, coupled_velocity, decoupled_velocity, fabricate
from tugwar_ros.model.reference import naive_velocity, reference_velocity


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=100, help="realizations (default 100)")
    parser.add_argument("--frequencies", type=int, default=200, help="frequencies over 0 < f <= 30 (default 200)")
    parser.add_argument("--sample", type=int, default=12, help="cases checked against scipy (default 12)")
    parser.add_argument("--tolerance", type=float, default=1e-3, help="coupled model tolerance (default 1e-3)")
    parser.add_argument("--seed", type=int, default=8)
    args = parser.parse_args()

    motor = load_motor(motor_directory() / "fig8.yaml")
    coefficients = compute_coefficients(fabricate(motor, args.count, 0.05, np.random.default_rng(args.seed)))
    frequencies = np.linspace(30.0 / args.frequencies, 30.0, args.frequencies)
    cases = args.count * args.frequencies
    print(f"Fig. 8 protocol: {args.count} realizations x {args.frequencies} frequencies (0 < f <= 30) "
          f"= {cases} cases, 3 helices, 3 sigma = 5 %")

    start = time.perf_counter()
    batch = coupled_velocity(coefficients, frequencies, tolerance=args.tolerance)
    batch_time = time.perf_counter() - start
    per_case = batch_time / cases
    print(f"  batched coupled model (tolerance {args.tolerance:g}): {batch_time:8.2f} s  "
          f"({per_case * 1e3:.3f} ms per case, {int(batch.steps.sum()):,} RK4 steps, "
          f"{int((~batch.converged).sum())} unconverged, largest error estimate {batch.error.max():.2e})")

    start = time.perf_counter()
    decoupled_velocity(coefficients, frequencies)
    floor = time.perf_counter() - start
    print(f"  decoupled closed form, Eq (31) (the floor):     {floor:8.4f} s  ({batch_time / floor:,.0f}x faster "
          "than the batch)")

    rng = np.random.default_rng(args.seed + 1)
    sample = rng.choice(cases, size=min(args.sample, cases), replace=False)
    naive_times, naive_errors, reference_errors = [], [], []
    for case in sample:
        row, column = divmod(int(case), args.frequencies)
        frequency = frequencies[column]
        start = time.perf_counter()
        naive = naive_velocity(coefficients, row, frequency)
        naive_times.append(time.perf_counter() - start)
        reference = reference_velocity(coefficients, row, frequency, settle=100.0, window=400.0, rtol=1e-9)
        reference_errors.append(abs(batch.velocity[row, column] - reference))
        naive_errors.append(abs(naive - reference))
    naive_per_case = float(np.mean(naive_times))
    print(f"  naive: solve_ivp RK45 rtol 1e-6, one case at a time ({len(sample)} sampled): "
          f"{naive_per_case * 1e3:.1f} ms per case -> {naive_per_case * cases:.0f} s for the batch")
    print(f"  speed-up of the batch per case over the naive way: {naive_per_case / per_case:,.0f}x")
    errors = np.array(reference_errors)
    print(f"  error against DOP853 rtol 1e-9 (window 400) on the sample: max {errors.max():.2e}, "
          f"median {np.median(errors):.2e} (naive way: max {max(naive_errors):.2e})")
    verdict = "meets" if batch_time < 20.0 and errors.max() <= 2e-3 else "MISSES"
    print(f"  goal (batch < 20 s, every sampled average within 2e-3): {verdict}")


if __name__ == "__main__":
    main()
