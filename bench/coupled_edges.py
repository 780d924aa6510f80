"""The coupled model's hard bands, as a test family: frequencies just past a helix's step-out and
at the edges of a p:q locking band, each with a long-window reference computed independently.

For seeded random motors (model.reference.random_family, and two-helix ones), this finds

  step-outs  every frequency at which one more helix starts to slip (located on a coarse grid
             by the reference's slip count, then bisected to 1e-9 relative), and
  lock edges the ends of each p:q band (p + q <= 5) in which two slipping helices lock
             (p nu_i = q nu_k): looked for where the model's rates on a fine grid say so, then
             bisected on whether the beat phase p phi_i - q phi_k of the reference stays bounded,

then places test frequencies at relative distances 1e-7 .. 1e-3 on both sides of each, and writes
every case with its reference <U_hat> to test/data/coupled_edges*.json, which
test/test_coupled_edges.py checks the model against (the model's estimate honest to 3x, or the
case reported unconverged).  The reference is classical RK4 at a fixed small step on the dense
Eq (18) (not the model's Dormand-Prince lanes, nor its rank-one form), Birkhoff-averaged over a
window of ``--window`` time units after ``--settle``: hundreds of the slowest slip or beat periods
the family has.

Usage: python bench/coupled_edges.py [--motors 6] [--issue-motor] [--seed 28] [--window 100000]
       [--out test/data/coupled_edges.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numba
import numpy as np
from limits import check_float, check_int, check_seed

from tugwar_ros.io.motor_file import motor_to_mapping
from tugwar_ros.model import motor_coefficients
from tugwar_ros.model.motor import Helix, Motor
from tugwar_ros.model.reference import random_family

DISTANCES = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3)  # relative, on both sides of each edge
REFERENCE_STEP = 0.01  # RK4 step, time units (against 0.0025: 2e-8 in U_hat on the two-helix motor)
DETECT_TIME = 20_000.0  # how long a bisection run waits for a slip or a beat phase to run away
LOCK_ORDERS = [(p, q) for p in range(1, 5) for q in range(1, 5) if p + q <= 5 and math.gcd(p, q) == 1]


@numba.njit(cache=True, inline="always")
def _rates(response, frequency, phase, sines, out):
    """out = f - G sin(phase), the dense Eq (18), without allocating."""
    n = phase.size
    for k in range(n):
        sines[k] = math.sin(phase[k])
    for i in range(n):
        total = 0.0
        for k in range(n):
            total += response[i, k] * sines[k]
        out[i] = frequency - total


@numba.njit(cache=True)
def _rk4(response, frequency, phase, step, steps, settle_steps):
    """RK4 on dphi/dtau = f - G sin(phi) from ``phase``; returns the final phase (unwrapped), the
    Birkhoff-weighted mean lag rate over the steps after ``settle_steps``, and the minimum and
    maximum of every phase after them (for the bounded-phase tests)."""
    n = phase.size
    p = phase.copy()
    stage, sines, k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    weighted = np.zeros(n)
    total = 0.0
    low, high = p.copy(), p.copy()
    averaged = steps - settle_steps
    for k in range(steps):
        _rates(response, frequency, p, sines, k1)
        for i in range(n):
            stage[i] = p[i] + 0.5 * step * k1[i]
        _rates(response, frequency, stage, sines, k2)
        for i in range(n):
            stage[i] = p[i] + 0.5 * step * k2[i]
        _rates(response, frequency, stage, sines, k3)
        for i in range(n):
            stage[i] = p[i] + step * k3[i]
        _rates(response, frequency, stage, sines, k4)
        weight = 0.0
        if k >= settle_steps:
            s = (k - settle_steps + 0.5) / averaged
            product = s * (1.0 - s)
            weight = math.exp(-1.0 / product) if product > 1e-3 else 0.0
            total += weight
        for i in range(n):
            increment = step / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            weighted[i] += weight * increment
            p[i] += increment
            if k == settle_steps:
                low[i] = p[i]
                high[i] = p[i]
            elif k > settle_steps:
                low[i] = min(low[i], p[i])
                high[i] = max(high[i], p[i])
    return p, weighted / (total * step), low, high


def dense_case(coefficients, row):
    mask = coefficients.mask[row]
    return (np.ascontiguousarray(coefficients.response[row][np.ix_(mask, mask)]),
            coefficients.propulsion[row, mask].copy())


def reference(response, propulsion, frequency, settle, window):
    """<U_hat> = sum_j A_j (f - <dphi_j/dtau>) (Eq 23), Birkhoff-averaged over ``window``."""
    steps, settle_steps = int((settle + window) / REFERENCE_STEP), int(settle / REFERENCE_STEP)
    _, rate, _, _ = _rk4(response, frequency, np.zeros(propulsion.size), REFERENCE_STEP, steps, settle_steps)
    return float(propulsion @ (frequency - rate)), rate


def slipping(response, frequency) -> np.ndarray:
    """Which helices slip at ``frequency``: their lag runs away over DETECT_TIME after a settle."""
    steps = int(DETECT_TIME / REFERENCE_STEP)
    _, _, low, high = _rk4(response, frequency, np.zeros(response.shape[0]), REFERENCE_STEP, steps, steps // 4)
    return high - low > 2.0 * np.pi


def beat_bounded(response, frequency, i, k, p, q) -> bool:
    """Whether p phi_i - q phi_k stays within a turn over DETECT_TIME (a p:q lock)."""
    steps = int(DETECT_TIME / REFERENCE_STEP)
    n = response.shape[0]
    start = np.zeros(n)
    final, _, _, _ = _rk4(response, frequency, start, REFERENCE_STEP, steps // 4, 0)
    end, _, _, _ = _rk4(response, frequency, final, REFERENCE_STEP, steps, 0)
    drift = p * (end[i] - final[i]) - q * (end[k] - final[k])
    return abs(drift) < 2.0 * np.pi


def bisect(test, low, high, rel=1e-9):
    """The edge between ``low`` (test False) and ``high`` (test True), to ``rel`` relative."""
    while high - low > rel * high:
        middle = 0.5 * (low + high)
        if test(middle):
            high = middle
        else:
            low = middle
    return 0.5 * (low + high)


def step_outs(response, top):
    """The frequencies where one more helix starts to slip, up to ``top``."""
    grid = np.linspace(0.02 * top, top, 40)
    counts = [int(slipping(response, f).sum()) for f in grid]
    edges = []
    for a, b, ca, cb in zip(grid[:-1], grid[1:], counts[:-1], counts[1:]):
        if cb > ca:
            edges.append(bisect(lambda f, ca=ca: int(slipping(response, f).sum()) > ca, a, b))
    return edges


def lock_edges(response, top, motor):
    """Ends of p:q locking bands between two slipping helices, up to ``top``.  The model's own
    rotation rates on a fine grid say where to look (a band can be a few hundredths wide); each
    end is then bisected on whether the beat phase of the independent integration stays bounded."""
    from tugwar_ros.model import coupled_velocity

    n = response.shape[0]
    grid = np.linspace(0.3 * top, top, 1500)
    rates = grid[:, None] - coupled_velocity(motor_coefficients([motor]), grid).rotation_rates[0][:, :n]  # lag rates
    edges = []
    for i in range(n):
        for k in range(i + 1, n):
            moving = (np.abs(rates[:, i]) > 1e-3) & (np.abs(rates[:, k]) > 1e-3)
            for p, q in LOCK_ORDERS:
                beat = np.abs(p * rates[:, i] - q * rates[:, k])
                locked = moving & (beat < 1e-6 * np.abs(rates[:, [i, k]]).max(axis=1))
                for a, b, la, lb in zip(grid[:-1], grid[1:], locked[:-1], locked[1:]):
                    if la != lb and beat_bounded(response, a, i, k, p, q) == la \
                            and beat_bounded(response, b, i, k, p, q) == lb:
                        edges.append(bisect(
                            lambda f, la=la, i=i, k=k, p=p, q=q: beat_bounded(response, f, i, k, p, q) != la, a, b))
    return edges


def two_helix_motors(count, rng):
    motors = []
    for number in range(count):
        helices = tuple(Helix(chirality=sign, pitch_angle=float(rng.uniform(0.4, 1.0)), turns=float(rng.uniform(2, 8)),
                              magnetization=float(rng.uniform(1, 10)), radius=1.0) for sign in (1, -1))
        motors.append(Motor(f"pair_{number}", helices, drag_ratio=0.5))
    return motors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motors", type=int, default=6, help="random motors, half of them two-helix")
    parser.add_argument("--issue-motor", action="store_true",
                        help="the two-helix motor of issue 28 first (its 1:2 locking band near f = 9.63)")
    parser.add_argument("--seed", type=int, default=28)
    parser.add_argument("--settle", type=float, default=20_000.0)
    parser.add_argument("--window", type=float, default=100_000.0)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "test/data/coupled_edges.json")
    args = parser.parse_args()
    check_int(parser, "--motors", args.motors, 0, 100)
    check_seed(parser, "--seed", args.seed)
    check_float(parser, "--settle", args.settle, 100.0, 1e6, unit=" time units")
    check_float(parser, "--window", args.window, 1000.0, 1e7, unit=" time units")
    rng = np.random.default_rng(args.seed)
    motors = two_helix_motors(args.motors - args.motors // 2, rng) + random_family(args.motors // 2, rng)
    if args.issue_motor:
        motors.insert(0, Motor("issue_28", tuple(Helix(chirality=sign, pitch_angle=angle, turns=4.0, radius=1.0,
                                                       magnetization=magnetization)
                                                 for sign, angle, magnetization in ((1, 0.75, 3.0), (-1, 0.55, 7.0))),
                               drag_ratio=0.5))
    coefficients = motor_coefficients(motors)
    cases, started = [], time.process_time()
    for row, motor in enumerate(motors):
        response, propulsion = dense_case(coefficients, row)
        top = 1.3 * float(coefficients.critical_frequencies[row, coefficients.mask[row]].max())
        edges = [("step-out", f) for f in step_outs(response, top)] + [("lock edge", f)
                                                                    for f in lock_edges(response, top, motor)]
        for kind, edge in edges:
            for distance in DISTANCES:
                for side in (-1.0, 1.0):
                    frequency = edge * (1.0 + side * distance)
                    velocity, _ = reference(response, propulsion, frequency, args.settle, args.window)
                    cases.append({"motor": row, "kind": kind, "edge": edge, "distance": side * distance,
                                  "frequency": frequency, "reference": velocity})
        print(f"{motor.name}: {len(edges)} edges ({', '.join(f'{k} {f:.6g}' for k, f in edges)}), "
              f"{time.process_time() - started:.0f} s CPU so far", flush=True)
    payload = {"about": "bench/coupled_edges.py: the coupled model's hard bands with long-window references",
               "seed": args.seed, "settle": args.settle, "window": args.window, "reference_step": REFERENCE_STEP,
               "motors": [motor_to_mapping(m) for m in motors], "cases": cases}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    print(f"{len(cases)} cases from {len(motors)} motors written to {args.out}")


if __name__ == "__main__":
    main()
