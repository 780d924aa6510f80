"""``tugwar montecarlo``: fabrication-error ensemble of one design (the protocol of Fig. 8)."""

from __future__ import annotations

import sys

import numpy as np

from tugwar_ros.cli.arguments import (
    add_cluster_options,
    add_frequency_grid,
    add_model_options,
    check_cells,
    check_solved,
    cluster_profile,
    finite_float,
    frequency_grid,
    load_motors,
    solver_options,
)
from tugwar_ros.cli.output import check_outputs, csv_text, emit, json_text
from tugwar_ros.model import monte_carlo
from tugwar_ros.model.montecarlo import SEED, check_ensemble_size
from tugwar_ros.validation import Range

MAX_REALIZATIONS = 100_000
REALIZATIONS = Range(1, MAX_REALIZATIONS, integer=True)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "montecarlo", help="fabrication-error Monte Carlo of a motor",
        description="K realizations of MOTOR with every design feature (theta, n, R, r, M of every helix) "
                    "drawn from a Gaussian with 3 sigma = ERROR x value; per frequency the design's velocity, "
                    "the ensemble mean and spread, and the fraction moving against the design.")
    parser.add_argument("motor", metavar="MOTOR.yaml", help="motor file or shipped motor name")
    parser.add_argument("--count", type=int, required=True, metavar="K", help="number of realizations")
    parser.add_argument("--error", type=finite_float, required=True, metavar="E",
                        help="relative fabrication error, 3 sigma = E x value (0.05 in Fig. 8)")
    parser.add_argument("--seed", type=int, required=True, metavar="S", help="random seed (reproducible)")
    add_frequency_grid(parser)
    add_model_options(parser, tolerance=5e-4, plot_help="also plot every realization to this PNG")
    add_cluster_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    check_outputs(args)
    solver = solver_options(args)
    REALIZATIONS.check(args.count, "", "--count")
    SEED.check(args.seed, "", "--seed")
    (motor,) = load_motors([args.motor])
    frequencies = frequency_grid(args)
    check_cells(args.count + 1, frequencies.size, args.model, "realizations")
    check_ensemble_size(args.count, motor.helix_count)
    # the realizations are drawn here, once; only their solving goes to the cluster
    with cluster_profile(args) as solve:
        result = monte_carlo(motor, frequencies, count=args.count, error=args.error, seed=args.seed,
                             profile=solve, **solver)
    check_solved("montecarlo", frequencies, np.vstack([result.nominal, result.velocities]),
                 np.vstack([result.nominal_converged, result.converged]),
                 "their velocities are less accurate than --tolerance")
    if args.format == "csv":
        text = csv_text(["frequency", "design", "mean", "spread", "wrong_way_fraction"],
                        [frequencies, result.nominal, result.mean, result.spread, result.wrong_way])
    else:
        text = json_text({"motor": motor.name, "count": args.count, "error": args.error, "seed": args.seed,
                          "model": args.model, "frequencies": frequencies, "design": result.nominal,
                          "mean": result.mean, "spread": result.spread, "wrong_way_fraction": result.wrong_way,
                          "realizations": result.velocities})
    # the plot first: if it cannot be written, the table's file is left as it was
    if args.plot:
        from tugwar_ros.plotting import plot_ensemble

        plot_ensemble(args.plot, frequencies, result.velocities, result.nominal,
                      title=f"{motor.name}: {args.count} realizations, 3 sigma = {args.error:g} x value")
    emit(text, args.out)
    print(f"tugwar montecarlo: {args.count} realizations of '{motor.name}' x {frequencies.size} frequencies "
          f"({args.model} model, seed {args.seed})", file=sys.stderr)
    return 0
