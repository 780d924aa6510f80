"""Benchmark: the batched coupled model on a random motor family, the issue-10 cases and Fig. 8.

Prints, all measured in this run: wall and CPU seconds of this process (the machine is shared, so
wall times carry other jobs' load; the speed-ups are CPU-time ratios measured in the same run):

  family   a seeded random family (2-4 helices, pitch 0.3-1.2 rad, turns 1-16, radius 0.3-2,
           magnetization 0.3-15 log-uniform, so weak helices are common) x frequencies up to 1.5x
           each motor's top step-out frequency (Eq 28): the batch's time per case, naive
           solve_ivp's (RK45, rtol 1e-6, one case at a time) on cases drawn uniformly, the worst
           true error against a DOP853 reference on a sample (half drawn at random, half the cases
           the model worked hardest on) and the worst ratio true error / estimate.
  weak     the issue's three-helix design with one weak helix: Monte Carlo 30 x 75 over
           0.2 <= f <= 15 (3 sigma = 5 %), and one point at f = 10 against one naive call.
  fig6     the Fig. 6 motor at f = 6.264673913043477 (slip rates near 1:2) against a DOP853
           reference over a 15,900-unit window.
  fig8     the Fig. 8 protocol, K realizations x F frequencies, against naive and a reference.
  mean-field  the closed-form closure of Eq (18) (model/mean_field.py) and the decoupled Eq (31)
           against the coupled model on the same random family and frequencies, and on fabricated
           tug-of-war motors (bench_control's inverse designs, 5 % error): error relative to each
           motor's peak |U| (rms and max over its frequencies), and CPU time per case as ratios
           (coupled / mean-field, mean-field / decoupled).

Usage: python bench/bench_model.py [--parts family,weak,fig6,fig8,mean-field] [--motors 12] [--frequencies 40]
       [--sample 16] [--naive-sample 48] [--reference-window 2000] [--seed 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from limits import check_float, check_int, check_seed, name_list

from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.io.paths import motor_directory
from tugwar_ros.model import (
    Prescription,
    compute_coefficients,
    coupled_velocity,
    decoupled_velocity,
    design_motor,
    fabricate,
    monte_carlo,
    motor_coefficients,
)
from tugwar_ros.model.mean_field import mean_field_velocity
from tugwar_ros.model.reference import naive_velocity, random_family, reference_velocity

DEFAULT_TOLERANCE = 2e-4  # coupled_velocity's default
REFERENCE_RTOLS = (1e-9, 1e-11)
PARTS = ("family", "weak", "fig6", "fig8", "mean-field")
FIG8_COUNT, FIG8_COLUMNS = 100, 200  # the Fig. 8 protocol: realizations x frequencies
MAX_MOTORS, MAX_FREQUENCIES = 1000, 1000  # family and mean-field: what one run may ask for
MAX_SAMPLE = 1000  # cases checked against DOP853 or timed naive, each a solve_ivp run of its own
MIN_WINDOW, MAX_WINDOW = 10.0, 100_000.0  # the family's DOP853 averaging window, time units


def family_verdict(speed_up: float, errors, ratios) -> str:
    """The family goals' verdict from the speed-up and the true errors and true/estimate ratios of
    the converged sampled cases: "MISSES" if any goal is missed, "not checked" if the speed-up meets
    but no converged case was compared (nothing to judge the error goals by), otherwise "meets"."""
    errors, ratios = np.asarray(errors, dtype=float), np.asarray(ratios, dtype=float)
    if not speed_up >= 100 or np.any(~(errors <= 4e-4)) or np.any(~(ratios <= 3)):
        return "MISSES"
    return "not checked" if errors.size == 0 else "meets"


def timed(function, *args, **kwargs):
    """The value, wall seconds and CPU seconds of this process (less sensitive to other jobs)."""
    start, cpu = time.perf_counter(), time.process_time()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start, time.process_time() - cpu


def warm_up() -> None:
    """The first call in a process loads the compiled kernel (numba's cache); time it apart."""
    coefficients = motor_coefficients([load_motor(motor_directory() / "fig6.yaml")])
    _, first, _ = timed(coupled_velocity, coefficients, [7.0])
    print(f"first call in this process (loads the compiled kernel): {first:.3f} s; not counted below")


def reference_pair(coefficients, row, frequency, window, estimate):
    """DOP853 references over ``window`` and ``window / 2``: the value, its own uncertainty and the
    rtol used.  At rtol 1e-9 a reference whose own uncertainty is above a third of the estimate it
    is to judge is done again at 1e-11: over 2000 time units of phases turning at 57 rad per unit
    DOP853 at 1e-9 drifts by 1e-4 (two helices, seen on the family), too coarse to judge by."""
    for rtol in REFERENCE_RTOLS:
        long = reference_velocity(coefficients, row, frequency, settle=200.0, window=window, rtol=rtol)
        short = reference_velocity(coefficients, row, frequency, settle=200.0, window=0.5 * window, rtol=rtol)
        if abs(long - short) <= estimate / 3.0:
            break
    return long, abs(long - short), rtol


def family(args) -> None:
    rng = np.random.default_rng(args.seed)
    motors = random_family(args.motors, rng)
    coefficients = [motor_coefficients([motor]) for motor in motors]
    grids = []
    for each in coefficients:
        top = 1.5 * each.critical_frequencies[each.mask].max()
        grids.append(np.linspace(top / args.frequencies, top, args.frequencies))
    cases = args.motors * args.frequencies
    helices = [motor.helix_count for motor in motors]
    print(f"family: {args.motors} random motors (seed {args.seed}; {min(helices)}-{max(helices)} helices) x "
          f"{args.frequencies} frequencies up to 1.5x each one's top step-out frequency = {cases} cases")
    results, batch_time, batch_cpu = [], 0.0, 0.0
    for each, grid in zip(coefficients, grids):
        result, seconds, cpu = timed(coupled_velocity, each, grid)
        results.append(result)
        batch_time += seconds
        batch_cpu += cpu
    steps = np.concatenate([r.steps[0] for r in results])
    error = np.concatenate([r.error[0] for r in results])
    converged = np.concatenate([r.converged[0] for r in results])
    velocity = np.concatenate([r.velocity[0] for r in results])
    per_case, per_case_cpu = batch_time / cases, batch_cpu / cases
    print(f"  coupled model (tolerance {DEFAULT_TOLERANCE:g}, one call per motor): {batch_time:.2f} s wall, "
          f"{batch_cpu:.2f} s CPU, {per_case * 1e3:.3f} ms per case (CPU {per_case_cpu * 1e3:.3f}); steps per "
          f"case median {np.median(steps):.0f}, mean {steps.mean():.0f}, max {steps.max()}; "
          f"{int((~converged).sum())} unconverged; largest finite estimate {error[np.isfinite(error)].max():.1e}")

    sample_rng = np.random.default_rng(args.seed + 1)
    # naive solve_ivp is timed on cases drawn uniformly (the family's mean cost, as the batch's is);
    # the references check the cases the model worked hardest on, and as many drawn at random
    timed_cases = sample_rng.choice(cases, size=min(args.naive_sample, cases), replace=False)
    naive_times, naive_cpu = [], []
    for case in timed_cases:
        row, column = divmod(int(case), args.frequencies)
        _, seconds, cpu = timed(naive_velocity, coefficients[row], 0, grids[row][column])
        naive_times.append(seconds)
        naive_cpu.append(cpu)
    naive_per_case, naive_per_case_cpu = float(np.mean(naive_times)), float(np.mean(naive_cpu))
    print(f"  naive solve_ivp RK45 rtol 1e-6, one case at a time ({len(timed_cases)} drawn uniformly): "
          f"{naive_per_case * 1e3:.1f} ms per case (CPU {naive_per_case_cpu * 1e3:.1f})")
    speed_up = naive_per_case_cpu / per_case_cpu
    print(f"  speed-up of the batch per case over naive: {speed_up:,.0f}x in CPU time, "
          f"{naive_per_case / per_case:,.0f}x in wall time (goal >= 100x)")
    hardest = np.argsort(steps)[::-1][: args.sample // 2]
    others = np.setdiff1d(np.arange(cases), hardest)
    sample = np.concatenate([hardest, sample_rng.choice(others, size=args.sample - hardest.size, replace=False)])
    rows = []
    for case in sample:
        row, column = divmod(int(case), args.frequencies)
        frequency = grids[row][column]
        reference, own, rtol = reference_pair(coefficients[row], 0, frequency, args.reference_window, error[case])
        rows.append((row, frequency, velocity[case], error[case], converged[case], reference, own, rtol))
    print(f"  against DOP853 at rtol 1e-9 (1e-11 where that is too coarse to judge by), window "
          f"{args.reference_window:g} (and half of it, for the reference's own uncertainty):")
    print("    motor  helices        f     coupled   estimate   reference   ref. unc.  rtol   true error  true/est")
    worst_error, worst_ratio = 0.0, 0.0
    compared_errors, compared_ratios = [], []
    for row, frequency, value, estimate, ok, reference, own, rtol in rows:
        true = abs(value - reference)
        ratio = true / estimate if estimate > 0 else (0.0 if true == 0 else np.inf)
        flag = "" if ok else "  (unconverged)"
        print(f"    {row:5d}  {helices[row]:7d}  {frequency:7.3f}  {value:10.6f}  {estimate:9.1e}  {reference:10.6f}  "
              f"{own:9.1e}  {rtol:5.0e}  {true:11.1e}  {ratio:8.2f}{flag}")
        if ok:
            worst_error, worst_ratio = max(worst_error, true), max(worst_ratio, ratio)
            compared_errors.append(true)
            compared_ratios.append(ratio)
    if compared_errors:
        print(f"  worst true error (converged cases): {worst_error:.1e} (goal <= 4e-4); worst true/estimate: "
              f"{worst_ratio:.2f} (goal <= 3)")
    else:
        print("  worst true error: no converged case among the sample, the error goals not checked")
    print(f"  family goals: {family_verdict(speed_up, compared_errors, compared_ratios)}")


def weak(args) -> None:
    motor = design_motor(Prescription((4.7612, 5.7544, 7.3565), (0.0, -0.1185, 0.7108), 0.69585), name="weak")
    frequencies = np.linspace(0.2, 15.0, 75)
    result, seconds, cpu = timed(monte_carlo, motor, frequencies, count=30, error=0.05, seed=8, tolerance=5e-4)
    print("weak helix design (tugwar design --frequencies 4.7612,5.7544,7.3565 --velocities 0,-0.1185,0.7108 "
          "--pitch-angle 0.69585): Monte Carlo 30 x 75, tolerance 5e-4 (tugwar montecarlo's default)")
    unconverged = int((result.errors > 5e-4).sum())  # inf included
    print(f"  {seconds:.2f} s wall, {cpu:.2f} s CPU ({seconds / result.velocities.size * 1e3:.2f} ms per case; "
          f"{unconverged} of {result.velocities.size} realizations' averages unconverged) (goal <= 5 s)")
    coefficients = motor_coefficients([motor])
    point, seconds, cpu = timed(coupled_velocity, coefficients, [10.0])
    _, naive_seconds, naive_cpu = timed(naive_velocity, coefficients, 0, 10.0)
    print(f"  one point at f = 10: {seconds * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU ({int(point.steps[0, 0])} "
          f"steps, estimate {point.error[0, 0]:.1e}); one naive solve_ivp call: {naive_seconds * 1e3:.1f} ms wall, "
          f"{naive_cpu * 1e3:.1f} ms CPU")


def fig6(args) -> None:
    coefficients = motor_coefficients([load_motor(motor_directory() / "fig6.yaml")])
    frequency = 6.264673913043477
    result, seconds, _ = timed(coupled_velocity, coefficients, [frequency])
    reference, reference_seconds, _ = timed(reference_velocity, coefficients, 0, frequency, settle=200.0,
                                         window=15_900.0, rtol=1e-10)
    value, estimate = result.velocity[0, 0], result.error[0, 0]
    true = abs(value - reference)
    verdict = "meets" if true <= min(estimate, 4e-4) else "MISSES"
    print(f"fig6 at f = {frequency}: coupled {value:.6f} (estimate {estimate:.1e}, {seconds * 1e3:.0f} ms); "
          f"DOP853 rtol 1e-10 over 15,900 units {reference:.6f} ({reference_seconds:.0f} s); true error {true:.1e}: "
          f"{verdict} (goal: within its estimate and 4e-4)")


def fig8(args) -> None:
    motor = load_motor(motor_directory() / "fig8.yaml")
    count, columns = FIG8_COUNT, FIG8_COLUMNS
    coefficients = compute_coefficients(fabricate(motor, count, 0.05, np.random.default_rng(8)))
    frequencies = np.linspace(30.0 / columns, 30.0, columns)
    cases = count * columns
    batch, batch_time, batch_cpu = timed(coupled_velocity, coefficients, frequencies, tolerance=1e-3)
    per_case = batch_cpu / cases
    _, floor, _ = timed(decoupled_velocity, coefficients, frequencies)
    print(f"fig8 protocol: {count} realizations x {columns} frequencies (0 < f <= 30), tolerance 1e-3: "
          f"{batch_time:.2f} s wall, {batch_cpu:.2f} s CPU ({per_case * 1e3:.3f} ms CPU per case, "
          f"{int((~batch.converged).sum())} unconverged); "
          f"decoupled closed form {floor:.4f} s")
    rng = np.random.default_rng(9)
    naive_times, errors = [], []
    for case in rng.choice(cases, size=args.sample, replace=False):
        row, column = divmod(int(case), columns)
        _, _, cpu = timed(naive_velocity, coefficients, row, frequencies[column])
        naive_times.append(cpu)
        reference = reference_velocity(coefficients, row, frequencies[column], settle=100.0, window=400.0, rtol=1e-9)
        errors.append(abs(batch.velocity[row, column] - reference))
    naive_per_case = float(np.mean(naive_times))
    print(f"  naive {naive_per_case * 1e3:.1f} ms CPU per case: speed-up {naive_per_case / per_case:,.0f}x (CPU); "
          f"error against DOP853 (window 400) on {args.sample} sampled: max {max(errors):.1e}")


def closure_errors(batches) -> None:
    """Per motor, |model - coupled| relative to its peak |U|, rms and max over its frequencies; CPU per case."""
    rows, cpu = {"mean-field": [], "decoupled": []}, {"coupled": 0.0, "mean-field": 0.0, "decoupled": 0.0}
    cases = 0
    for coefficients, grid in batches:
        coupled, _, seconds = timed(coupled_velocity, coefficients, grid)
        cpu["coupled"] += seconds
        closure, _, seconds = timed(mean_field_velocity, coefficients, grid)
        cpu["mean-field"] += seconds
        decoupled, _, seconds = timed(decoupled_velocity, coefficients, grid)
        cpu["decoupled"] += seconds
        peak = np.abs(coupled.velocity).max(axis=1, keepdims=True)
        for name, value in (("mean-field", closure), ("decoupled", decoupled)):
            relative = np.abs(value - coupled.velocity) / peak
            rows[name].extend(zip(np.sqrt((relative**2).mean(axis=1)), relative.max(axis=1)))
        cases += coupled.velocity.size
    for name, values in rows.items():
        values = np.array(values)
        print(f"  {name:>10}: error / peak |U| per motor: rms median {np.median(values[:, 0]):.1e}, worst "
              f"{values[:, 0].max():.1e}; max over frequencies median {np.median(values[:, 1]):.1e}, worst "
              f"{values[:, 1].max():.1e}")
    print(f"  CPU per case: coupled {cpu['coupled'] / cases * 1e6:.0f} us, mean-field {cpu['mean-field'] / cases * 1e6:.2f} "
          f"us, decoupled {cpu['decoupled'] / cases * 1e6:.2f} us: coupled / mean-field "
          f"{cpu['coupled'] / cpu['mean-field']:,.0f}x, mean-field / decoupled {cpu['mean-field'] / cpu['decoupled']:.1f}x")


def mean_field(args) -> None:
    rng = np.random.default_rng(args.seed)
    motors = random_family(args.motors, rng)
    batches = []
    for motor in motors:
        coefficients = motor_coefficients([motor])
        top = 1.5 * coefficients.critical_frequencies[coefficients.mask].max()
        batches.append((coefficients, np.linspace(top / args.frequencies, top, args.frequencies)))
    print(f"mean-field closure against the coupled model (tolerance {DEFAULT_TOLERANCE:g}): the family, "
          f"{args.motors} motors x {args.frequencies} frequencies up to 1.5x each one's top step-out (seed {args.seed})")
    closure_errors(batches)
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_control import FABRICATION_ERROR, FIELD, PHYSICAL, random_fleet

    from tugwar_ros.model.fleet import Fleet

    designs = random_fleet(np.random.default_rng(args.seed), args.motors)
    fabricated = Fleet(designs, np.zeros((len(designs), 3)), axis=np.array([0.0, 0.0, 1.0]),
                       length_scale=PHYSICAL.length_scale, omega_per_tesla=PHYSICAL.characteristic_frequency / FIELD,
                       fabrication_errors=[FABRICATION_ERROR] * len(designs), seed=args.seed).coefficients
    grid = np.linspace(15.0 / args.frequencies, 15.0, args.frequencies)  # f = F in Hz at 5 mT (bench_control)
    print(f"  fabricated tug-of-war motors (bench_control's designs, 5 % error), {args.motors} x {args.frequencies} "
          "frequencies in 0-15 Hz:")
    closure_errors([(fabricated, grid)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated, of {', '.join(PARTS)}")
    parser.add_argument("--motors", type=int, default=12, help="family: random motors (default 12)")
    parser.add_argument("--frequencies", type=int, default=40, help="family: frequencies per motor (default 40)")
    parser.add_argument("--sample", type=int, default=16,
                        help="family: cases checked against DOP853, half of them the hardest (default 16); "
                             "fig8: cases checked against naive and DOP853")
    parser.add_argument("--naive-sample", type=int, default=48,
                        help="family: cases drawn uniformly to time naive solve_ivp on (default 48)")
    parser.add_argument("--reference-window", type=float, default=2000.0,
                        help="family: the DOP853 reference's averaging window (default 2000)")
    parser.add_argument("--seed", type=int, default=10, help="seed of the random motor family (default 10)")
    args = parser.parse_args()
    parts = name_list(parser, "--parts", args.parts, PARTS)
    check_int(parser, "--motors", args.motors, 1, MAX_MOTORS)
    check_int(parser, "--frequencies", args.frequencies, 1, MAX_FREQUENCIES)
    check_int(parser, "--naive-sample", args.naive_sample, 1, MAX_SAMPLE)
    check_float(parser, "--reference-window", args.reference_window, MIN_WINDOW, MAX_WINDOW, unit=" time units")
    check_seed(parser, "--seed", args.seed)
    if "family" in parts:  # half the hardest cases and half drawn at random, without repeats
        cases = args.motors * args.frequencies
        if cases < 2:
            parser.error(f"--motors {args.motors} --frequencies {args.frequencies}: {cases} case; allowed: at least "
                         "2 cases for --parts family (its --sample checks at least 2)")
        most = min(cases, MAX_SAMPLE)
        check_int(parser, "--sample", args.sample, 2, most, f"integers 2 .. {most} for --parts family (at most its "
                  f"{args.motors} x {args.frequencies} = {cases} cases, and {MAX_SAMPLE})")
    if "fig8" in parts:
        check_int(parser, "--sample", args.sample, 1, MAX_SAMPLE, f"integers 1 .. {MAX_SAMPLE} for --parts fig8")
    warm_up()
    for part in PARTS:
        if part in parts:
            globals()[part.replace("-", "_")](args)


if __name__ == "__main__":
    main()
