"""``tugwar design``: inverse design (Eqs 39-43) and its check against the coupled model."""

from __future__ import annotations

import sys

from tugwar_ros.cli.arguments import finite_float, number_list
from tugwar_ros.cli.output import emit
from tugwar_ros.io.motor_file import dump_motor
from tugwar_ros.model import Prescription, design_motor
from tugwar_ros.model.coupled import MAX_HELICES
from tugwar_ros.model.design import DEFAULT_TURNS_RADIUS
from tugwar_ros.model.motor import DEFAULT_DRAG_RATIO
from tugwar_ros.model.verification import verify_design


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "design", help="design a motor from prescribed transition points",
        description="Find helices whose decoupled profile passes through (f_i, U_i), i = 1..N (Eqs 39-43). "
                    "U_1 = 0 is the tug-of-war design (no motion below f_1). The motor file goes to stdout "
                    "(or --out); the check against the coupled model goes to stderr.")
    parser.add_argument("--frequencies", type=number_list, required=True, metavar="F1,...,FN",
                        help="transition frequencies, strictly increasing, > 0")
    parser.add_argument("--velocities", type=number_list, required=True, metavar="U1,...,UN",
                        help="velocities at the transition points")
    parser.add_argument("--pitch-angle", type=finite_float, required=True, metavar="THETA",
                        help="pitch angle shared by all helices, rad, 0 < THETA < pi/2")
    parser.add_argument("--drag-ratio", type=finite_float, default=DEFAULT_DRAG_RATIO, metavar="RHO",
                        help=f"c_par / c_perp (default: {DEFAULT_DRAG_RATIO})")
    parser.add_argument(
        "--turns-radius",
        type=finite_float,
        default=DEFAULT_TURNS_RADIUS,
        metavar="A",
        help=f"n_j R_j, the same for all helices; no effect on the profile (default: {DEFAULT_TURNS_RADIUS})",
    )
    parser.add_argument("--name", default="design", help="motor name (default: design)")
    parser.add_argument("--out", metavar="FILE", help="write the motor file here instead of stdout")
    parser.set_defaults(func=run)


# transition points (= helices): what the coupled model that checks the design takes (coupled.MAX_HELICES)
MAX_POINTS = MAX_HELICES


def run(args) -> int:
    from tugwar_ros.cli.output import check_output
    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.io.motor_file import check_motor_name

    check_output(args.out, "--out")
    check_motor_name(args.name, "--name")  # the motor file it writes must be one tugwar reads
    if len(args.frequencies) > MAX_POINTS:
        raise TugwarInputError(f"--frequencies: {len(args.frequencies)} transition points; allowed: 1..{MAX_POINTS} "
                               f"(one helix each; the check against the coupled model takes at most {MAX_HELICES})")
    prescription = Prescription(tuple(args.frequencies), tuple(args.velocities), args.pitch_angle,
                                args.drag_ratio, args.turns_radius)
    motor = design_motor(prescription, name=args.name)
    report = verify_design(motor, prescription)  # before the motor file is written: a failed check leaves none
    emit(dump_motor(motor), args.out)
    print(report.text(), file=sys.stderr)
    return 0
