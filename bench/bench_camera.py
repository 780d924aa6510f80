"""Benchmark: what the camera and the field-state guard cost the swimmer simulator.

The simulator with a camera integrates exactly to every exposure (more, shorter RK4 calls) and
publishes every frame; the guard checks every field node and every step's state.  Measured here,
in one run so that a busy machine's load cancels in the ratios:
  - a real SwimmerSimulator node (its DDS publishers, no subscribers) driven tick by tick without
    /clock: ``--seconds`` of sim time of a constant 4 Hz field sampled at 200 Hz, ticks of 0.2 s
    (``tugwar lab`` at x20), no camera (the baseline) and cameras at 30, 250 and 1000 fps;
  - Fleet.advance alone over the same field, with the guard and with it switched off.
Each simulator case is timed ``--repeat`` times, each Fleet case 3 x ``--repeat`` times, interleaved;
the best time counts.

Usage: python bench/bench_camera.py [--motors 8] [--seconds 60] [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from limits import MAX_SECONDS, check_float, check_int

from tugwar_ros.fleets import lab_fleet
from tugwar_ros.io.lab_file import lab_from_mapping
from tugwar_ros.io.paths import motor_directory
from tugwar_ros.model import fleet as fleet_module
from tugwar_ros.model.fleet import FieldHistory

FREQUENCY, FIELD, SAMPLE, TICK = 4.0, 0.005, 0.005, 0.2  # Hz, T, s, s
MAX_MOTORS, MAX_REPEAT = 64, 100  # what one run may ask for


def make_lab(motors: int, camera: dict | None):
    designs = ("lab_low", "lab_mid", "lab_high")
    data = {"length_scale": 1e-6, "characteristic_frequency": 2 * math.pi, "reference_field": FIELD, "seed": 3,
            "fleet": [{"name": f"m{k}", "motor": str(motor_directory() / f"{designs[k % 3]}.yaml"),
                       "position": [k * 1e-5, 0.0, 0.0], "fabrication_error": 0.05} for k in range(motors)]}
    if camera:
        data["camera"] = camera
    return lab_from_mapping(data, "bench")


def field_samples(seconds: float):
    times = np.arange(0.0, seconds + SAMPLE, SAMPLE)
    return times, np.mod(2 * math.pi * FREQUENCY * times, 2 * math.pi)


def run_node(context, lab, seconds: float) -> tuple[float, int]:
    """Wall seconds to simulate ``seconds`` tick by tick, and the frames published."""
    from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator

    node = SwimmerSimulator(lab=lab, context=context)
    node.timer.cancel()  # driven here, not by its wall-clock timer
    times, phases = field_samples(seconds)
    node.field = FieldHistory(keep=times.size)
    for t, phase in zip(times, phases):
        node.field.append(float(t), float(phase), 2 * math.pi * FREQUENCY, FIELD)
    frames = 0
    start = time.perf_counter()
    for tick in range(1, int(round(seconds / TICK)) + 1):
        node.now = tick * TICK
        node.advance_to(node.now)
        if node.camera is not None:
            node.frames += node.camera.deliver(node.state_time)
            frames += len(node.frames)
            for frame in node.frames:
                node.publish_frame(frame)
            node.frames.clear()
        node.publish()
    elapsed = time.perf_counter() - start
    assert np.all(np.isfinite(node.fleet.positions()))
    node.destroy_node()
    return elapsed, frames


def run_fleet(lab, seconds: float, guarded: bool) -> float:
    """Wall seconds of Fleet.advance alone over ``seconds`` in 0.2 s chunks, guard on or off."""
    saved = fleet_module.usable_field, fleet_module.keep_finite
    if not guarded:
        fleet_module.usable_field = lambda phase, amplitude: (phase, amplitude, 0)
        fleet_module.keep_finite = lambda angle, previous: (angle, 0)
    try:
        fleet, step = lab_fleet(lab), 0.004
        steps = int(round(TICK / step))
        start = time.perf_counter()
        for tick in range(int(round(seconds / TICK))):
            nodes = tick * TICK + 0.5 * step * np.arange(2 * steps + 1)
            fleet.advance(2 * math.pi * FREQUENCY * nodes, np.full(nodes.size, FIELD), step)
        return time.perf_counter() - start
    finally:
        fleet_module.usable_field, fleet_module.keep_finite = saved


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motors", type=int, default=8, help="motors in the fleet (default 8)")
    parser.add_argument("--seconds", type=float, default=60.0, help="sim seconds per case (default 60)")
    parser.add_argument("--repeat", type=int, default=3, help="timings per case, the best counts (default 3)")
    args = parser.parse_args()
    check_int(parser, "--motors", args.motors, 1, MAX_MOTORS)
    check_float(parser, "--seconds", args.seconds, TICK, MAX_SECONDS, unit=f" s, a multiple of the tick {TICK:g} s")
    if abs(args.seconds / TICK - round(args.seconds / TICK)) > 1e-9:
        parser.error(f"--seconds {args.seconds!r}: allowed multiples of the tick {TICK:g} s in [{TICK:g}, {MAX_SECONDS:g}]")
    check_int(parser, "--repeat", args.repeat, 1, MAX_REPEAT)
    import rclpy

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    cameras = {"no camera": None,
               "camera 30 fps": {"frame_rate": 30.0, "position_noise": 2e-7, "latency": 0.05},
               "camera 250 fps": {"frame_rate": 250.0, "position_noise": 2e-7, "latency": 0.05},
               "camera 1000 fps": {"frame_rate": 1000.0, "position_noise": 2e-7, "latency": 0.05}}
    labs = {name: make_lab(args.motors, camera) for name, camera in cameras.items()}
    best = {name: math.inf for name in cameras}
    frames = {}
    fleet_best = {True: math.inf, False: math.inf}
    try:
        for _ in range(args.repeat):
            for name, lab in labs.items():
                elapsed, frames[name] = run_node(context, lab, args.seconds)
                best[name] = min(best[name], elapsed)
            for _ in range(3):  # the guard's few percent need more samples than the camera's factors
                for guarded in (False, True):
                    fleet_best[guarded] = min(fleet_best[guarded], run_fleet(labs["no camera"], args.seconds, guarded))
    finally:
        context.try_shutdown()
    print(f"swimmer simulator, {args.motors} motors, {args.seconds:g} s of sim time in ticks of {TICK:g} s "
          f"(best of {args.repeat}):")
    base = best["no camera"]
    for name in cameras:
        print(f"  {name:16s} {best[name]:7.3f} s wall  x{best[name] / base:5.2f}  "
              f"{frames.get(name, 0):6d} frames  {args.seconds / best[name]:7.1f} x real time")
    print(f"Fleet.advance alone (best of {3 * args.repeat}): guard off {fleet_best[False]:.3f} s, "
          f"guard on {fleet_best[True]:.3f} s, "
          f"x{fleet_best[True] / fleet_best[False]:.3f}")


if __name__ == "__main__":
    main()
