"""docs/control.png: the same fleet under both strategies, closed loop in sim time (no DDS).

The shipped three-motor lab (config/lab.yaml), seen by a camera at 30 fps with 0.2 um noise and
50 ms latency; top row: true positions along the axis (dotted: goals), bottom row: the commanded
field frequency; left sequential, right simultaneous.  Seeded.

Usage: python bench/plot_strategies.py [--lab config/lab.yaml] [--out docs/control.png] [--seed 3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from limits import check_seed

from tugwar_ros.cli.output import check_output, plot_suffixes
from tugwar_ros.control import Planner, Settings
from tugwar_ros.control.simulation import run_closed_loop
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.fleets import lab_fleet, lab_fleet_model
from tugwar_ros.io.lab_file import load_lab
from tugwar_ros.model.camera import Camera, CameraSpec

CAMERA = CameraSpec(frame_rate=30.0, position_noise=0.2e-6, latency=0.05)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lab", default=None, help="lab file (default: the shipped config/lab.yaml)")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "control.png"))
    parser.add_argument("--seed", type=int, default=3, help="seed of the fabrication, noise and camera (default 3)")
    args = parser.parse_args()
    check_seed(parser, "--seed", args.seed)
    try:
        lab = load_lab(args.lab)
        check_output(args.out, "--out", plot_suffixes())  # before the runs: a path the plot cannot take
    except TugwarInputError as error:
        parser.error(f"--lab: {error}" if not str(error).startswith("--out") else str(error))
    from tugwar_ros.plotting import plt, save

    axis = lab.rotation_axis
    goals = lab.goals() @ axis
    figure, axes = plt.subplots(2, 2, sharex=True, sharey="row", figsize=(10.0, 5.6), constrained_layout=True)
    for column, strategy in enumerate(("sequential", "simultaneous")):
        planner = Planner(lab_fleet_model(lab), goals, Settings(strategy=strategy))
        result = run_closed_loop(planner, lab_fleet(lab), Camera(CAMERA, args.seed), amplitude=lab.reference_field,
                                 duration=300.0, linger=2.0)
        stamps, truth = np.array(result.stamps), np.array(result.truth)
        top, bottom = axes[0, column], axes[1, column]
        for row, name in enumerate(lab.names):
            line, = top.plot(stamps, truth[:, row] * 1e6, label=name)
            top.axhline(goals[row] * 1e6, color=line.get_color(), linestyle=":", linewidth=1.0)
        error = np.abs(result.final_truth - goals).max() * 1e6
        top.set_title(f"{strategy}: {result.mode.value} at {result.end_time:.1f} s (largest error {error:.2f} um)")
        bottom.step(stamps, result.frequency, where="post", color="0.2", linewidth=1.0)
        bottom.axhline(0.0, color="0.6", linewidth=0.8)
        bottom.set_xlabel("sim time (s)")
        print(f"{strategy}: {result.mode.value} at {result.end_time:.1f} s, largest final error {error:.2f} um")
    axes[0, 0].set_ylabel("true position along the axis (um)")
    axes[1, 0].set_ylabel("commanded frequency (Hz)")
    axes[0, 0].legend(fontsize="small")
    print(f"wrote {save(figure, args.out)}")


if __name__ == "__main__":
    main()
