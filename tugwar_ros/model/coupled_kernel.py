"""The compiled inner loop of :mod:`tugwar_ros.model.coupled`: Dormand-Prince 5(4) on Eq (18) per
case at a fixed step per window, accumulating the bump-weighted window sums and the embedded
error estimate.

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

# Dormand & Prince (1980), RK5(4)7M: nodes are implied by the rows; B5 the fifth-order weights
# (= the last row, first same as last), E = B5 - B4 the embedded fourth-order difference
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0,
                          -1.0 / 40.0)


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
def dormand_prince(gain, correction, propulsion, drive, phase, rate, dt, increment, error, stage, k, torque, size):
    """One step of one case: the fifth-order ``increment``, then ``rate`` = rhs(phase + increment)
    (first same as last) and ``error``, the fourth-order embedded solution's local error.
    ``rate`` = rhs(phase) on entry."""
    for j in range(size):
        stage[j] = phase[j] + dt * A21 * rate[j]
    lag_rates(gain, correction, propulsion, drive, stage, k[0], torque, size)
    for j in range(size):
        stage[j] = phase[j] + dt * (A31 * rate[j] + A32 * k[0, j])
    lag_rates(gain, correction, propulsion, drive, stage, k[1], torque, size)
    for j in range(size):
        stage[j] = phase[j] + dt * (A41 * rate[j] + A42 * k[0, j] + A43 * k[1, j])
    lag_rates(gain, correction, propulsion, drive, stage, k[2], torque, size)
    for j in range(size):
        stage[j] = phase[j] + dt * (A51 * rate[j] + A52 * k[0, j] + A53 * k[1, j] + A54 * k[2, j])
    lag_rates(gain, correction, propulsion, drive, stage, k[3], torque, size)
    for j in range(size):
        stage[j] = phase[j] + dt * (A61 * rate[j] + A62 * k[0, j] + A63 * k[1, j] + A64 * k[2, j] + A65 * k[3, j])
    lag_rates(gain, correction, propulsion, drive, stage, k[4], torque, size)
    for j in range(size):
        increment[j] = dt * (B1 * rate[j] + B3 * k[1, j] + B4 * k[2, j] + B5 * k[3, j] + B6 * k[4, j])
        stage[j] = phase[j] + increment[j]
        error[j] = dt * (E1 * rate[j] + E3 * k[1, j] + E4 * k[2, j] + E5 * k[3, j] + E6 * k[4, j])
    lag_rates(gain, correction, propulsion, drive, stage, rate, torque, size)
    for j in range(size):
        error[j] += dt * E7 * rate[j]


@numba.njit(cache=True, nogil=True)
def advance(gain, correction, propulsion, drive, helices, dt, window_start, window, time, phase, turns, rate,
             sums, weights, error_sum, peak_rate, steps, max_steps):
    """Run every case to the end of its window (or ``max_steps``): steps of dt, accumulating the
    bump-weighted increments over the whole window and over each half, and the bump-weighted
    local errors of the embedded fourth-order solution over the whole window.  ``peak_rate``
    keeps the fastest lag rate any helix reached (at the steps).  A case touches only its own row
    and its own ``helices`` real slots (padded slots stay zero).

    Phases are kept in [-pi, pi) (sin of a small angle is cheaper than of a large one, and as
    accurate), their whole turns counted in ``turns``: the slips."""
    width = phase.shape[1]
    increment, error, stage, torque = np.empty(width), np.empty(width), np.empty(width), np.empty(width)
    k = np.empty((5, width))
    for b in range(phase.shape[0]):
        size, h, start, length = helices[b], dt[b], window_start[b], window[b]
        g, c, a, f = gain[b], correction[b], propulsion[b], drive[b]
        x, v, total, local = phase[b], rate[b], sums[b], error_sum[b]
        t, count, peak = time[b], steps[b], peak_rate[b]
        while t < start + length and count < max_steps:
            s = (t + 0.5 * h - start) / length
            whole, first, second = bump_at(s), bump_at(2.0 * s), bump_at(2.0 * s - 1.0)
            dormand_prince(g, c, a, f, x, v, h, increment, error, stage, k, torque, size)
            # weight each step's own increment (not the right-hand side at a point): a locked
            # phase of the discrete trajectory then averages to zero, free of the step's drift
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
                local[j] += whole * error[j]
                peak = max(peak, abs(v[j]))
            weights[b, 0] += whole
            weights[b, 1] += first
            weights[b, 2] += second
            t += h
            count += 1
        time[b], steps[b], peak_rate[b] = t, count, peak
