"""Benchmark: the lab's swimmer simulator and selector, on one core.

Prints, all measured in this run:
  - the simulator's real-time factor (and, apart, that of its physics alone) (sim seconds per wall second) with 10, 100 and 1000
    three-helix motors (lab_mid, 2 % fabrication error each), field samples at 200 Hz, fixed
    RK4 step ``max_step``, publishing over DDS at 50 Hz of sim time: every topic
    (swimmers/poses, per-motor pose and helices, markers at 10 Hz), and swimmers/poses only;
  - the baseline: the same physics one motor at a time (the RK4 loop over motors the simulator
    avoids), and the speed-up of the vectorized step;
  - the selector's decision latency (one control tick: feedback, learning, choice, command and
    status published), in closed loop on the planner's own prediction (the motors move by the
    learned table's velocity at each command; a placed fleet gets new seeded goals), against the
    baseline of rebuilding the decoupled velocity table at every decision.

The simulator node's own code runs (``advance_to`` on ``FieldHistory`` samples, ``publish``); its
wall timer is not spun, so the numbers are the node's work, not the executor's idle time.

Usage: OMP_NUM_THREADS=1 python bench/bench_lab.py [--sim-seconds 4] [--counts 10,100,1000]
       [--naive-seconds 0.2] [--decisions 300]
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402
from limits import MAX_SECONDS, check_float, check_int, int_list  # noqa: E402

from tugwar_ros.io.lab_file import MAX_FLEET, lab_from_mapping, load_lab  # noqa: E402
from tugwar_ros.io.paths import motor_directory  # noqa: E402
from tugwar_ros.model.coupled import helix_rates  # noqa: E402

FIELD_RATE, PUBLISH_RATE, FREQUENCY = 200.0, 50.0, 3.8  # Hz
MAX_NAIVE_SECONDS, MAX_DECISIONS = 60.0, 100_000  # what one run may ask for


def fleet_lab(count: int):
    return lab_from_mapping({
        "length_scale": 1e-6, "characteristic_frequency": 2 * math.pi, "reference_field": 0.005, "seed": 1,
        "fleet": [{"name": f"m{k}", "motor": str(motor_directory() / "lab_mid.yaml"),
                   "position": [1e-5 * (k % 100), 1e-5 * (k // 100), 0.0], "fabrication_error": 0.02}
                  for k in range(count)]}, "bench")


def simulate(simulator, sim_seconds: float, publish: bool = True) -> float:
    """Wall seconds the node spends on ``sim_seconds``: field samples in, integration, publishing."""
    omega = 2 * math.pi * FREQUENCY
    field_step, publish_step = 1.0 / FIELD_RATE, 1.0 / PUBLISH_RATE
    t_field = simulator.field.last_time or 0.0
    now = simulator.state_time
    started = time.perf_counter()
    end = now + sim_seconds
    while now < end - 1e-12:
        now += publish_step
        while t_field < now - 1e-12:
            t_field += field_step
            simulator.field.append(t_field, math.fmod(omega * t_field, 2 * math.pi), omega, 0.005)
        simulator.now = now
        simulator.advance_to(now)
        if publish:
            simulator.publish()
    return time.perf_counter() - started


def naive_seconds_per_sim_second(simulator, sim_seconds: float) -> float:
    """The same RK4 on the same field, one motor at a time (the loop the simulator vectorizes)."""
    fleet, step = simulator.fleet, simulator.config["max_step"]
    steps = int(sim_seconds / step)
    omega_field = 2 * math.pi * FREQUENCY
    omega = fleet.omega_per_tesla * 0.005
    started = time.perf_counter()
    for row in range(fleet.count):
        response = fleet.response[row:row + 1]
        angle = np.zeros((1, fleet.mask.shape[1]))
        for k in range(steps):
            t = k * step
            p0, p1, p2 = omega_field * t, omega_field * (t + 0.5 * step), omega_field * (t + step)
            k1 = omega * helix_rates(response, p0, angle)
            k2 = omega * helix_rates(response, p1, angle + 0.5 * step * k1)
            k3 = omega * helix_rates(response, p1, angle + 0.5 * step * k2)
            k4 = omega * helix_rates(response, p2, angle + step * k3)
            angle = angle + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (time.perf_counter() - started) / (steps * step)


def main() -> None:
    import rclpy
    from rclpy.parameter import Parameter

    from tugwar_ros.control import Mode
    from tugwar_ros.control.planner import ENDED
    from tugwar_ros.control.tables import velocity_table
    from tugwar_ros.nodes.selector import Selector
    from tugwar_ros.nodes.swimmer_simulator import SwimmerSimulator

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sim-seconds", type=float, default=4.0, help="sim time per measurement (default 4)")
    parser.add_argument("--counts", default="10,100,1000", help="fleet sizes (default 10,100,1000)")
    parser.add_argument("--naive-seconds", type=float, default=0.2, help="sim time of the naive baseline")
    parser.add_argument("--decisions", type=int, default=300, help="selector ticks timed (default 300)")
    args = parser.parse_args()
    check_float(parser, "--sim-seconds", args.sim_seconds, 1.0 / PUBLISH_RATE, MAX_SECONDS,
                unit=f" s (at least one publishing period, 1/{PUBLISH_RATE:g} Hz)")
    counts = int_list(parser, "--counts", args.counts, 1, MAX_FLEET, allowed=f"fleets of 1 .. {MAX_FLEET} motors "
                      "(the lab file's limit)")
    check_float(parser, "--naive-seconds", args.naive_seconds, 0.01, MAX_NAIVE_SECONDS,
                unit=" s (at least a few RK4 steps of max_step)")
    check_int(parser, "--decisions", args.decisions, 1, MAX_DECISIONS)

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    try:
        print(f"swimmer_simulator: three-helix motors (lab_mid), field {FREQUENCY:g} Hz sampled at {FIELD_RATE:g} Hz, "
              f"publishing at {PUBLISH_RATE:g} Hz, {args.sim_seconds:g} s of sim time, one core")
        print(f"{'motors':>7} {'topics':>8} {'step ms':>8} {'real-time factor':>17} {'physics only':>13} "
              f"{'naive physics':>14} {'physics: vectorized / naive':>28}")
        for count in counts:
            lab = fleet_lab(count)
            naive = None
            for topics in ("all", "poses"):
                overrides = [Parameter("use_sim_time", value=True)]
                if topics == "poses":
                    overrides += [Parameter("per_motor_topics", value=False), Parameter("publish_markers", value=False)]
                simulator = SwimmerSimulator(lab=lab, context=context, parameter_overrides=overrides)
                simulator.timer.cancel()
                simulate(simulator, 0.2)  # warm up
                wall = simulate(simulator, args.sim_seconds)
                factor = args.sim_seconds / wall
                physics = args.sim_seconds / simulate(simulator, args.sim_seconds, publish=False)
                if naive is None:
                    naive = 1.0 / naive_seconds_per_sim_second(simulator, args.naive_seconds)
                print(f"{count:7d} {topics:>8} {simulator.config['max_step'] * 1e3:8.3g} {factor:16.1f}x "
                      f"{physics:12.1f}x {naive:13.2f}x {physics / naive:27.1f}x")
                simulator.destroy_node()

        lab = load_lab()
        selector = Selector(lab=lab, context=context)
        selector.timer.cancel()
        selector.amplitude = lab.reference_field
        selector.positions = lab.positions()
        selector.pacing.field_arrived(0.5)  # a field state stamped before the poses: the planner moves
        selector.pacing.decision_time = 1.0  # the stamp decided on
        selector.tick()  # builds the tables
        # closed loop on the planner's own prediction: each slot the motors move by the learned table's
        # velocity at the command, so segments close, the learner fits every FIT_INTERVAL and rests
        # settle as in a run; a placed fleet gets new (seeded) goals
        rng = np.random.default_rng(1)
        planner, axis, slot = selector.planner, lab.rotation_axis, 1.0 / selector.config["control_rate"]
        start = lab.positions() @ axis
        latencies, modes = [], []
        for tick in range(1, args.decisions + 1):
            selector.pacing.decision_time = 1.0 + tick * slot
            started = time.perf_counter()
            selector.tick()
            latencies.append(time.perf_counter() - started)
            modes.append(planner.mode)
            table = planner.learned_table
            velocity = table.velocity[:, int(np.argmin(np.abs(table.frequencies - planner.command)))]
            selector.positions = selector.positions + np.outer(velocity * slot, axis)
            if planner.mode in ENDED:
                planner.set_goals(start + rng.uniform(-30e-6, 30e-6, start.size))
        moving = sum(mode is Mode.MOVING for mode in modes)
        if not moving:  # a decision that never reached the planner's strategy measures nothing
            raise SystemExit("bench_lab: the selector never moved; its decision latency was not measured")
        shares = ", ".join(f"{mode.value} {sum(m is mode for m in modes) / len(modes):.0%}" for mode in Mode
                           if any(m is mode for m in modes))
        c = selector.config
        rebuild = []
        for _ in range(max(10, args.decisions // 10)):
            started = time.perf_counter()
            velocity_table(lab.motors, lab.characteristic_frequency, lab.length_scale, lab.reference_field,
                           c["max_frequency"], c["frequency_resolution"], "decoupled")
            rebuild.append(time.perf_counter() - started)
        latency, baseline = float(np.median(latencies)), float(np.median(rebuild))
        print(
            f"selector: decision latency median {latency * 1e3:.3f} ms, p95 {np.percentile(latencies, 95) * 1e3:.3f} ms, "
            f"max {max(latencies) * 1e3:.3f} ms ({len(lab.names)} motors, {selector.planner.table.frequencies.size} table "
            f"frequencies, {len(latencies)} ticks: {shares}; {planner.learner.count} segments learned); "
            f"baseline (rebuild the decoupled table per decision) {baseline * 1e3:.3f} ms: "
            f"{baseline / latency:.1f}x faster"
        )
        selector.destroy_node()
    finally:
        context.try_shutdown()


if __name__ == "__main__":
    main()
