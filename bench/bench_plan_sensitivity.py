"""Benchmark: how much of a plan's time a wrong velocity table wastes, by the kind of error.

The simultaneous planner runs the LP's minimum-time dwell times on the table it believes.  Run on
the realized (true) fleet, a column k of that plan makes progress toward the goals at the rate
pi* . U*_k, where pi* are the dual prices of the LP on the true table (s per m of each motor's
remaining displacement); the rest of each second, its true reduced cost r*_k = 1 - pi* . U*_k, is
wasted (Eq: T*(e) - T*(e - U*_k dt) = (1 - r*_k) dt for a small step dt while the true basis holds).
The figure is the plan's wasted fraction, sum_k t_k r*_k / sum_k t_k, 0 for a plan that is optimal
on the truth.  If every second wasted that much, the run would take 1 / (1 - wasted) times the bound.

Part 1, tables (no simulation; the same seeded fleets and goals as bench_control.py): the LP is solved
on a table with one kind of error and its plan scored on the true table, per trial:

- the planner's 240 offered columns of the true table (its frequency subsample);
- independent relative noise on every entry (3 %, 10 %);
- every motor's profile stretched along the frequency axis by its own normal factor (sigma 0.5 %,
  1 %, 2 %, 4 %): each step-out cusp moved by that fraction, the shape kept;
- the fabricated motors' own parameters in the decoupled form (Eq 31, the shipped learner's) and
  in the mean-field closure of Eq (18): the best a learner of that form could know;
- the designs in the same two forms: the planner's start before learning.

Part 2, ``--closed-loop N``: N closed-loop trials of the default (learning) planner and of the
known-table diagnostic; every constant-command stretch of a run is charged its loss t - (T*(before)
- T*(after)) on the truth, and the wasted fraction of the time spent moving is printed by the
time into the run and by the largest remaining error.

Usage: OMP_NUM_THREADS=1 python bench/bench_plan_sensitivity.py [--size 8] [--trials 20] [--seed 1]
       [--closed-loop 0] [--jobs 2]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from bench_control import (  # noqa: E402
    BOUND_FREQUENCIES,
    CAMERA,
    FIELD,
    KNOWN,
    MAX_FLEET,
    MAX_TRIALS,
    PHYSICAL,
    SIM_LIMIT,
    fabricated_fleet,
    placed,
    realized_table,
    setup_trial,
    trial_planner,
    trial_seeds,
)
from limits import check_seed, workers  # noqa: E402
from machine import describe  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

from tugwar_ros.control.lp import dwell_times, offered_columns  # noqa: E402
from tugwar_ros.control.simulation import run_closed_loop  # noqa: E402
from tugwar_ros.control.tables import (  # noqa: E402
    DEFAULT_FREQUENCY_RESOLUTION,
    DEFAULT_MAX_FREQUENCY,
    velocity_table,
)
from tugwar_ros.model.camera import Camera  # noqa: E402

NOISE_LEVELS = (0.03, 0.10)  # relative, independent per entry
STRETCH_LEVELS = (0.005, 0.01, 0.02, 0.04)  # relative sigma of each motor's frequency stretch
DRAWS = 4  # random perturbations per trial and level
FORMS = (("decoupled", "decoupled (Eq 31)"), ("mean-field", "mean-field closure of Eq 18"))  # closed forms
ELAPSED_EDGES = (0.0, 20.0, 40.0, 70.0, 110.0, math.inf)  # s into the run
ERROR_EDGES = (0.0, 5e-6, 10e-6, 20e-6, math.inf)  # m, the largest remaining true error


def reduced_costs(velocity: np.ndarray, displacement: np.ndarray) -> tuple[float, np.ndarray]:
    """The LP optimum T* (s) on every moving column of ``velocity`` (M, F) and each column's reduced
    cost 1 - pi . U_k (F,), pi the equality constraints' dual prices (HiGHS, in um as
    :func:`~tugwar_ros.control.lp.dwell_times` scales it, which does not return them); NaN where
    infeasible."""
    columns = np.flatnonzero(np.abs(velocity).max(axis=0) > 0)
    result = linprog(np.ones(columns.size), A_eq=velocity[:, columns] * 1e6, b_eq=displacement * 1e6,
                     bounds=(0, None), method="highs")
    if result.status != 0:
        return math.nan, np.full(velocity.shape[1], math.nan)
    return float(result.fun), 1.0 - result.eqlin.marginals @ (velocity * 1e6)


def wasted_fraction(true_reduced: np.ndarray, believed: np.ndarray, displacement: np.ndarray,
                    columns: np.ndarray) -> float:
    """The fraction of the plan's time that the planner's LP (:func:`~tugwar_ros.control.lp.dwell_times`)
    on the ``believed`` table (M, F) wastes on the truth: sum_k t_k r*_k / sum_k t_k over its dwell
    times t on ``columns``; NaN if it has no exact plan."""
    plan = dwell_times(believed, displacement, columns)
    if not plan.exact or plan.total_time <= 0:
        return math.nan
    return float(plan.times @ true_reduced[plan.columns] / plan.total_time)


def stretched(velocity: np.ndarray, frequencies: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """Each motor's row U_m(F (1 + factor_m)): its step-out cusps moved by -factor_m of F, its shape kept."""
    return np.stack([np.interp(frequencies * (1.0 + factor), frequencies, row) for row, factor in zip(velocity, factors)])


def true_trial(size: int, seed: int):
    """bench_control's seeded trial: its designs, goals (M,) m, planner's model, fabricated fleet and the
    true velocity table (M, F) of that fleet at BOUND_FREQUENCIES."""
    motors, start, goals, model = setup_trial(size, seed)
    fleet = fabricated_fleet(motors, start, seed)
    return motors, goals, model, fleet, realized_table(fleet, PHYSICAL.characteristic_frequency)


def table_trial(size: int, seed: int) -> dict:
    """Part 1 for one seeded trial: the wasted fraction of the plan on each kind of wrong table."""
    motors, goals, _, fleet, truth = true_trial(size, seed)
    omega = PHYSICAL.characteristic_frequency
    _, reduced = reduced_costs(truth, goals)
    every = np.flatnonzero(BOUND_FREQUENCIES != 0)
    rng = np.random.default_rng(seed)
    out = {"true table, every column": wasted_fraction(reduced, truth, goals, every),
           "true table, the planner's 240 columns": wasted_fraction(reduced, truth, goals,
                                                                    offered_columns(BOUND_FREQUENCIES, truth))}
    for level in NOISE_LEVELS:
        out[f"independent noise {level:.0%} per entry"] = float(np.nanmean([
            wasted_fraction(reduced, truth * (1 + level * rng.standard_normal(truth.shape)), goals, every)
            for _ in range(DRAWS)]))
    for level in STRETCH_LEVELS:
        out[f"each motor stretched in F, sigma {level:.1%}"] = float(np.nanmean([
            wasted_fraction(reduced, stretched(truth, BOUND_FREQUENCIES, level * rng.standard_normal(size)), goals,
                            every) for _ in range(DRAWS)]))
    for form, label in FORMS:
        out[f"the fabricated motors, {label}"] = wasted_fraction(reduced, realized_table(fleet, omega, form), goals,
                                                                 every)
    for form, label in FORMS:
        design = velocity_table(motors, omega, PHYSICAL.length_scale, FIELD, DEFAULT_MAX_FREQUENCY,
                                DEFAULT_FREQUENCY_RESOLUTION, form)  # BOUND_FREQUENCIES' grid
        out[f"the designs, {label}"] = wasted_fraction(reduced, design.velocity, goals, every)
    return out


def stretches(frequency: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) decision indices of each run of one commanded frequency, last = the next one's first."""
    change = np.flatnonzero(np.diff(frequency) != 0) + 1
    edges = np.concatenate([[0], change, [frequency.size - 1]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def loss_trial(size: int, seed: int, strategy: str) -> dict:
    """Part 2 for one seeded trial: the closed loop's stretches, each with its loss on the truth."""
    _, goals, model, fleet, truth = true_trial(size, seed)
    planner = trial_planner(strategy, model, goals, truth)
    result = run_closed_loop(planner, fleet, Camera(CAMERA, seed), amplitude=FIELD, duration=SIM_LIMIT)
    stamps, error = np.array(result.stamps), goals - np.array(result.truth)
    frequency = np.array(result.frequency)
    to_go = {}

    def time_to_go(index: int) -> float:
        if index not in to_go:
            to_go[index] = reduced_costs(truth, error[index])[0]
        return to_go[index]

    rows = []
    for first, last in stretches(frequency):
        duration = float(stamps[last] - stamps[first])
        rows.append({"moving": result.modes[first].value == "moving", "at": float(stamps[first]), "time": duration,
                     "largest": float(np.abs(error[first]).max()),
                     "loss": duration - (time_to_go(first) - time_to_go(last))})
    return {"bound": time_to_go(0), "end": result.end_time, "stretches": rows,
            "success": placed(result, goals, planner.settings.goal_tolerance)}


def print_tables(outcomes: list) -> None:
    names = list(outcomes[0])
    print(f"{'table the LP plans on':>52} {'wasted fraction: median':>24} {'mean':>6} {'1 / (1 - median)':>17}")
    for name in names:
        values = np.array([o[name] for o in outcomes], dtype=float)
        median, mean = (float(statistic(values)) for statistic in (np.nanmedian, np.nanmean))
        shown = [round(value, 9) + 0.0 for value in (median, mean)]  # + 0.0: no '-0.00' for a -1e-17
        print(f"{name:>52} {shown[0]:24.2f} {shown[1]:6.2f} {1 / (1 - median):16.2f}x")


def print_losses(strategy: str, outcomes: list) -> None:
    rows = [row for o in outcomes for row in o["stretches"] if row["moving"] and math.isfinite(row["loss"])]
    time_, loss = np.array([r["time"] for r in rows]), np.array([r["loss"] for r in rows])
    at, largest = np.array([r["at"] for r in rows]), np.array([r["largest"] for r in rows])
    ratio = np.array([o["end"] / o["bound"] for o in outcomes if o["success"]])  # as bench_control counts
    print(f"{strategy}: placed {ratio.size} of {len(outcomes)}, median time / bound {np.nanmedian(ratio):.2f}x; "
          f"moving {time_.sum():.0f} s, "
          f"of it wasted {loss.sum():.0f} s ({loss.sum() / time_.sum():.2f})")
    for label, values, edges, unit in (("s into the run", at, ELAPSED_EDGES, 1.0),
                                       ("um largest error", largest, ERROR_EDGES, 1e6)):
        cells = []
        for low, high in zip(edges[:-1], edges[1:]):
            inside = (values >= low) & (values < high)
            span = f"{low * unit:g}-{high * unit:g}"
            cells.append(f"{span}: {loss[inside].sum() / time_[inside].sum():.2f} of {time_[inside].sum():.0f} s"
                         if inside.any() else f"{span}: -")
        print(f"  wasted by {label}: " + "; ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=8)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--closed-loop", type=int, default=0, metavar="N",
                        help="also decompose N closed-loop trials of the default planner and the known-table diagnostic")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    if not 1 <= args.size <= MAX_FLEET or not 1 <= args.trials <= MAX_TRIALS or not 0 <= args.closed_loop <= MAX_TRIALS:
        parser.error(f"--size {args.size} --trials {args.trials} --closed-loop {args.closed_loop}: allowed fleets of "
                     f"1-{MAX_FLEET} motors, 1-{MAX_TRIALS} trials and 0-{MAX_TRIALS} closed-loop trials")
    check_seed(parser, "--seed", args.seed)
    jobs = workers(parser, args.jobs, max(args.trials, args.closed_loop))
    seeds = trial_seeds(args.seed, args.size, args.trials)
    started = time.perf_counter()
    print(f"plan sensitivity: {args.trials} seeded trials of {args.size} motors (bench_control's, seed set "
          f"{args.seed}); each plan scored on the true table by its dual prices")
    print(describe())
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        print_tables(list(pool.map(table_trial, [args.size] * len(seeds), seeds)))
        if args.closed_loop:
            loops = trial_seeds(args.seed, args.size, args.closed_loop)
            for strategy in ("simultaneous", KNOWN):
                print_losses(strategy, list(pool.map(loss_trial, [args.size] * len(loops), loops,
                                                     [strategy] * len(loops))))
    print(f"total wall time {time.perf_counter() - started:.0f} s ({jobs} processes)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
