"""``tugwar profile``: nondimensional <U_hat> per frequency for one or more motors."""

from __future__ import annotations

import numpy as np

from tugwar_ros.cli.arguments import (
    add_cluster_options,
    add_frequency_grid,
    add_model_options,
    check_cells,
    check_solved,
    cluster_profile,
    frequency_grid,
    load_motors,
    solver_options,
)
from tugwar_ros.cli.output import check_outputs, csv_text, emit, json_text
from tugwar_ros.model import motor_coefficients, transition_points


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "profile", help="velocity-frequency profile of motors",
        description="Mean nondimensional swimming velocity <U_hat> at each nondimensional frequency "
                    "f = omega_h / Omega (negative f: the field turns the other way).")
    parser.add_argument("motors", nargs="+", metavar="MOTOR.yaml",
                        help="motor files, or names of shipped motors (fig5, fig6, ...)")
    add_frequency_grid(parser)
    add_model_options(parser, tolerance=2e-4, plot_help="also plot the profiles to this PNG")
    add_cluster_options(parser)
    parser.set_defaults(func=run)


def finite_or_null(values) -> list:
    """The values as a list, None (JSON null) where one is not finite: an estimate that is
    infinite because its case did not converge."""
    return [float(value) if np.isfinite(value) else None for value in np.asarray(values, dtype=float)]


def unconverged_cases(names, frequencies, profile) -> list[dict]:
    """Each case whose average did not converge or has no finite estimate, named."""
    bad = ~np.asarray(profile.converged, dtype=bool) | ~np.isfinite(profile.error)
    return [{"motor": names[row], "frequency": float(frequencies[column])} for row, column in np.argwhere(bad)]


def run(args) -> int:
    check_outputs(args)
    solver = solver_options(args)
    motors = load_motors(args.motors)
    frequencies = frequency_grid(args)
    check_cells(len(motors), frequencies.size, args.model)
    coefficients = motor_coefficients(motors)
    with cluster_profile(args) as solve:  # velocity_profile itself unless --workers / --scheduler
        profile = solve(coefficients, frequencies, **solver)
    check_solved("profile", frequencies, profile.velocity, profile.converged, "see the error column")
    names = [motor.name for motor in motors]
    critical = [transition_points(coefficients, row).frequencies for row in range(len(motors))]
    if args.format == "csv":
        text = csv_text(["frequency"] + names, [frequencies] + list(profile.velocity))
    else:
        text = json_text({
            "model": args.model,
            "frequencies": frequencies,
            "motors": {name: {"velocity": profile.velocity[row], "error": finite_or_null(profile.error[row]),
                              "critical_frequencies": critical[row]}
                       for row, name in enumerate(names)},
            "unconverged": unconverged_cases(names, frequencies, profile),
        })
    # the plot first: if it cannot be written, the table's file is left as it was
    if args.plot:
        from tugwar_ros.model import decoupled_velocity
        from tugwar_ros.plotting import plot_profiles

        analytic = None
        if args.model == "coupled":
            analytic = dict(zip(names, decoupled_velocity(coefficients, frequencies)))
        plot_profiles(args.plot, frequencies, dict(zip(names, profile.velocity)), analytic=analytic,
                      title=f"velocity-frequency profile ({args.model} model)")
    emit(text, args.out)
    return 0
