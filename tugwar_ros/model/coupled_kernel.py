"""The compiled inner loop of :mod:`tugwar_ros.model.coupled`: RK4 on Eq (18) per case, with its
shadow run at twice the step, accumulating the bump-weighted window sums.

numba, cached on disk (``cache=True``: the first run after installing compiles, later processes
load), without the GIL (``nogil=True``: ROS executor threads keep running beside a long average).
Each case is integrated on its own, in its own row and real helices only, so its result does not
depend on which other cases share the batch.  Imported only when a coupled average is computed.
"""

from __future__ import annotations

import math

import numba
import numpy as np

TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, nogil=True)
def bump_at(s: float) -> float:
    """``coupled.bump`` of one number (below exp(-1000) it is zero without calling exp)."""
    product = s * (1.0 - s)
    if product <= 1e-3:
        return 0.0
    return math.exp(-1.0 / product)


@numba.njit(cache=True, nogil=True)
def lag_rates(gain, correction, propulsion, drive, phase, out, torque, size):
    """dphi/dtau = f - G sin(phi) of one case's first ``size`` (real) helices, Eq (18) in phase-lag
    form.  G = alpha^-1 diag(M V) is applied in its rank-one form (see ``MotorCoefficients``):
    G x = g*x - c (A . (g*x)) with x = sin(phi)."""
    dot = 0.0
    for j in range(size):
        torque[j] = gain[j] * math.sin(phase[j])
        dot += propulsion[j] * torque[j]
    for j in range(size):
        out[j] = drive[j] - torque[j] + correction[j] * dot


@numba.njit(cache=True, nogil=True)
def rk4(gain, correction, propulsion, drive, phase, rate, dt, increment, stage, slopes, torque, size):
    """The increment of one classic RK4 step of one case; ``rate`` = rhs(phase) is known already."""
    for j in range(size):
        stage[j] = phase[j] + 0.5 * dt * rate[j]
    lag_rates(gain, correction, propulsion, drive, stage, slopes[0], torque, size)
    for j in range(size):
        stage[j] = phase[j] + 0.5 * dt * slopes[0, j]
    lag_rates(gain, correction, propulsion, drive, stage, slopes[1], torque, size)
    for j in range(size):
        stage[j] = phase[j] + dt * slopes[1, j]
    lag_rates(gain, correction, propulsion, drive, stage, slopes[2], torque, size)
    for j in range(size):
        increment[j] = dt / 6.0 * (rate[j] + 2.0 * slopes[0, j] + 2.0 * slopes[1, j] + slopes[2, j])


@numba.njit(cache=True, nogil=True)
def wrapped(angle: float) -> float:
    """``angle`` brought back into [-pi, pi) by one turn at most (a step advances less than one)."""
    if angle >= math.pi:
        return angle - TWO_PI
    if angle < -math.pi:
        return angle + TWO_PI
    return angle


@numba.njit(cache=True, nogil=True)
def advance(gain, correction, propulsion, drive, helices, dt, window_start, window, time, phase, turns, rate,
             shadow_phase, shadow_rate, sums, weights, shadow_sum, shadow_weight, peak_rate, steps, max_steps):
    """Run every case to the end of its window (or ``max_steps``): pairs of RK4 steps of dt and one
    shadow step of 2 dt, accumulating the bump-weighted increments of the whole window and of its
    two halves (main run) and of the whole window (shadow).  A case touches only its own row and
    its own ``helices`` real slots (padded slots stay zero).

    ``peak_rate`` keeps the fastest lag rate any helix reached (main run, at the steps).

    Phases are kept in [-pi, pi) (sin of a small angle is cheaper than of a large one, and as
    accurate), the main run's whole turns counted in ``turns``: the slips."""
    width = phase.shape[1]
    increment, stage, torque = np.empty(width), np.empty(width), np.empty(width)
    slopes = np.empty((3, width))
    for b in range(phase.shape[0]):
        size, h, start, length = helices[b], dt[b], window_start[b], window[b]
        g, c, a, f = gain[b], correction[b], propulsion[b], drive[b]
        x, v, y, w, total = phase[b], rate[b], shadow_phase[b], shadow_rate[b], sums[b]
        t, count, peak = time[b], steps[b], peak_rate[b]
        while t < start + length and count < max_steps:
            pair_start = t
            for _ in range(2):
                s = (t + 0.5 * h - start) / length
                whole, first, second = bump_at(s), bump_at(2.0 * s), bump_at(2.0 * s - 1.0)
                rk4(g, c, a, f, x, v, h, increment, stage, slopes, torque, size)
                # weight each step's own increment (not the right-hand side at a point): a locked
                # phase of the discrete trajectory then averages to zero, free of the O(h^4) drift
                for j in range(size):
                    advanced = x[j] + increment[j]
                    if advanced >= math.pi:
                        advanced -= TWO_PI
                        turns[b, j] += 1.0
                    elif advanced < -math.pi:
                        advanced += TWO_PI
                        turns[b, j] -= 1.0
                    x[j] = advanced
                    total[0, j] += whole * increment[j]
                    total[1, j] += first * increment[j]
                    total[2, j] += second * increment[j]
                weights[b, 0] += whole
                weights[b, 1] += first
                weights[b, 2] += second
                lag_rates(g, c, a, f, x, v, torque, size)
                for j in range(size):
                    peak = max(peak, abs(v[j]))
                t += h
            whole = bump_at((pair_start + h - start) / length)
            rk4(g, c, a, f, y, w, 2.0 * h, increment, stage, slopes, torque, size)
            for j in range(size):
                y[j] = wrapped(y[j] + increment[j])
                shadow_sum[b, j] += whole * increment[j]
            shadow_weight[b] += whole
            lag_rates(g, c, a, f, y, w, torque, size)
            count += 2
        time[b], steps[b], peak_rate[b] = t, count, peak
