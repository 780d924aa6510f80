"""Benchmark: planner parameters against the defaults, trial by trial on the same seeded trials.

The closed-loop trials of ``bench_control.py`` are chaotic: any change of the policy moves one
trial's time by up to 2x either way, so the median of 20 trials moves by 0.1-0.2x for changes that
do nothing on average.  A change is judged here on paired trials instead: each of bench_control's
seeded trials (the same fabricated fleet, goals, thermal and camera noise) runs once with the
selector's defaults and once with ``--set`` parameters, and the figure is the mean over the trials
of log(time with the change / time with the defaults), with a bootstrap 95 % interval (negative:
the change is faster).  An interval that contains 0 says the change is not measurably better or
worse on these trials.  Success is judged by the truth, as in bench_control.py; the log ratio is
over the trials both runs placed, and the failures are counted beside it.

Usage: OMP_NUM_THREADS=1 python bench/bench_paired.py --set fleet_stop_fraction=0.85 [--set NAME=VALUE ...]
       [--size 8] [--trials 20] [--seeds 1,2] [--strategy simultaneous] [--jobs 2]

Parameters are the selector node's (docs/parameters.md), with the same allowed values.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from bench_control import MAX_FLEET, MAX_TRIALS, trial, trial_seeds  # noqa: E402
from limits import MAX_SEED, int_list, workers  # noqa: E402
from machine import describe  # noqa: E402

from tugwar_ros.control import STRATEGIES, Settings  # noqa: E402
from tugwar_ros.control.tables import check_table_size  # noqa: E402
from tugwar_ros.errors import TugwarInputError  # noqa: E402
from tugwar_ros.nodes.selector import PLANNER_KEYS, SPECS  # noqa: E402

BOOTSTRAP_SAMPLES = 4000
# the planner's parameters a comparison may change: not the strategy (--strategy), not the time limit
# (the trials' sim duration), not autostart (a run that never starts) and not goal_tolerance (success
# is judged by it: a looser one would "place" faster by a weaker test).  max_frequency and
# frequency_resolution may change; the bound stays the defaults' (15 Hz, 0.02 Hz grid)
COMPARABLE = ({field.name for field in dataclasses.fields(Settings)} & PLANNER_KEYS) - {"strategy", "time_limit",
                                                                                        "autostart", "goal_tolerance"}
MAX_SEEDS = 10


def parse_setting(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` as the selector parameter NAME would take it (its type, its allowed values)."""
    name, equals, raw = text.partition("=")
    specs = {spec.name: spec for spec in SPECS if spec.name in COMPARABLE}
    if not equals or name not in specs:
        raise ValueError(f"--set {text!r}: allowed: NAME=VALUE with NAME one of the comparable parameters, "
                         f"{', '.join(sorted(specs))}")
    spec = specs[name]
    try:
        if isinstance(spec.default, bool):
            if raw.lower() not in ("true", "false"):
                raise ValueError
            value = raw.lower() == "true"
        elif isinstance(spec.default, int):
            value = int(raw)
        elif isinstance(spec.default, float):
            value = float(raw)
        else:
            value = raw
    except ValueError:
        raise ValueError(f"--set {text!r}: {name} takes {spec.allowed()}") from None
    problem = spec.problem(value)
    if problem:
        raise ValueError(f"--set {text!r}: {problem}")
    return name, value


def run_pair(size: int, seed: int, strategy: str, settings: dict) -> tuple[dict, dict]:
    """The same trial with the defaults and with ``settings``: (default, changed) outcomes."""
    default, changed = trial(size, seed, [strategy]), trial(size, seed, [strategy], settings)
    return default[strategy] | {"bound": default["bound"]}, changed[strategy]


def paired_statistics(default_times, changed_times, default_ok, changed_ok, rng) -> dict:
    """Trial-by-trial comparison: counts, mean log ratio over the trials both placed, its bootstrap interval."""
    both = default_ok & changed_ok
    ratio = np.log(changed_times[both] / default_times[both])
    if ratio.size == 0:
        return {"faster": 0, "slower": 0, "mean": math.nan, "low": math.nan, "high": math.nan, "pairs": 0}
    samples = rng.integers(0, ratio.size, size=(BOOTSTRAP_SAMPLES, ratio.size))
    means = ratio[samples].mean(axis=1)
    return {"faster": int((ratio < 0).sum()), "slower": int((ratio > 0).sum()), "mean": float(ratio.mean()),
            "low": float(np.percentile(means, 2.5)), "high": float(np.percentile(means, 97.5)), "pairs": ratio.size}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", dest="settings", action="append", default=[], metavar="NAME=VALUE",
                        help="a selector parameter for the changed runs (repeatable; at least one)")
    parser.add_argument("--size", type=int, default=8, help="motors per fleet (default 8)")
    parser.add_argument("--trials", type=int, default=20, help="trials per seed set (default 20)")
    parser.add_argument("--seeds", default="1,2", help="bench_control's --seed values, comma-separated (default 1,2)")
    parser.add_argument("--strategy", default="simultaneous", choices=STRATEGIES)
    parser.add_argument("--jobs", type=int, default=2, help="trials run in parallel processes (default 2)")
    args = parser.parse_args()
    if not args.settings:
        parser.error("--set NAME=VALUE: at least one parameter to compare against the defaults")
    try:
        settings = dict(parse_setting(text) for text in args.settings)
    except ValueError as error:
        parser.error(str(error))
    seeds = int_list(parser, "--seeds", args.seeds, 0, MAX_SEED, most=MAX_SEEDS)
    if not (1 <= args.size <= MAX_FLEET and 1 <= args.trials <= MAX_TRIALS):
        parser.error(f"--size {args.size} --trials {args.trials}: allowed fleets of "
                     f"1-{MAX_FLEET} motors and 1-{MAX_TRIALS} trials")
    jobs = workers(parser, args.jobs, len(seeds) * args.trials)
    try:  # the changed planner's settings (every range and cross-parameter rule) and the velocity table
        #   it would allocate, refused before any trial runs
        table = Settings(**settings)
        check_table_size(table.max_frequency, table.frequency_resolution, args.size)
    except TugwarInputError as error:
        parser.error(f"--set {' '.join(args.settings)}: {error}")
    change = " ".join(f"{name}={value}" for name, value in settings.items())
    print(f"paired trials (bench_control's): {args.size} motors, {args.trials} trials per seed set {args.seeds}; "
          f"the {args.strategy} planner with its defaults against {change}; success and times by the truth")
    print(describe())
    print(f"{'seed':>4} {'default: success':>17} {'median / bound':>15} {'changed: success':>17} "
          f"{'median / bound':>15} {'faster':>7} {'slower':>7} {'mean log ratio (95 % interval)':>31}")
    started = time.perf_counter()
    rng = np.random.default_rng(0)
    every = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {seed: [pool.submit(run_pair, args.size, trial_seed, args.strategy, settings)
                          for trial_seed in trial_seeds(seed, args.size, args.trials)] for seed in seeds}
        for seed in seeds:
            rows = [future.result() for future in futures[seed]]
            every.extend(rows)
            report(str(seed), rows, rng)
    if len(seeds) > 1:
        report("all", every, rng)
    print(f"log ratio: mean over the trials both runs placed of log(changed time / default time); negative: the "
          f"change is faster. Total wall time {time.perf_counter() - started:.0f} s ({jobs} processes)")


def report(label: str, rows, rng) -> None:
    default = {key: np.array([d[key] for d, _ in rows]) for key in ("success", "time", "bound")}
    changed = {key: np.array([c[key] for _, c in rows]) for key in ("success", "time")}
    default_ok = default["success"] & np.isfinite(default["time"])
    changed_ok = changed["success"] & np.isfinite(changed["time"])
    bound = default["bound"].astype(float)

    def median_ratio(times, ok):
        ratio = times[ok] / bound[ok]
        ratio = ratio[np.isfinite(ratio)]
        return float(np.median(ratio)) if ratio.size else math.nan

    stats = paired_statistics(default["time"], changed["time"], default_ok, changed_ok, rng)
    interval = f"{stats['mean']:+.3f} ({stats['low']:+.3f} .. {stats['high']:+.3f})"
    print(f"{label:>4} {default_ok.mean():17.0%} {median_ratio(default['time'], default_ok):14.2f}x "
          f"{changed_ok.mean():17.0%} {median_ratio(changed['time'], changed_ok):14.2f}x {stats['faster']:7d} "
          f"{stats['slower']:7d} {interval:>31}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
