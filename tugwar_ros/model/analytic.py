"""Closed forms: the single helix (Eq 9), the decoupled model (Eqs 27-31) and its transition points.

All frequencies are nondimensional, f = omega_h / Omega; a negative frequency means the field
turns the other way, and every velocity changes sign with it: U(-f) = -U(f).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.coefficients import MotorCoefficients

TINY_FREQUENCY = 1e-100  # nondimensional |f| below which squares of frequencies are not formed


def mean_rotation_rate(frequency, critical_frequency):
    """<dTheta/dtau> of a helix that steps out at ``critical_frequency`` (Eqs 9, 29, 30).

    Synchronous (= f) up to the step-out frequency, then f - sqrt(f^2 - f_c^2). Odd in f.
    Broadcasts over any shapes.
    """
    frequency = np.asarray(frequency, dtype=float)
    magnitude = np.abs(frequency)
    critical = np.abs(np.asarray(critical_frequency, dtype=float))
    slip = np.sqrt(np.clip(magnitude**2 - critical**2, 0.0, None))
    # the squares underflow below |f| ~ 1e-154: there sqrt(f - f_c) sqrt(f + f_c) (elsewhere the
    # square form is kept, to the bit: the planner is chaotic, and its benchmark is on record)
    tiny = magnitude < TINY_FREQUENCY
    if np.any(tiny):
        slip = np.where(tiny, np.sqrt(np.clip(magnitude - critical, 0.0, None)) * np.sqrt(magnitude + critical), slip)
    return np.sign(frequency) * (magnitude - slip)


def checked_frequencies(frequencies) -> np.ndarray:
    """``frequencies`` as a float array, or one line (TugwarInputError) unless it is one-dimensional and finite."""
    try:
        frequencies = np.asarray(frequencies, dtype=float)
    except (TypeError, ValueError):
        raise TugwarInputError("frequencies are not numbers; allowed: a one-dimensional array of finite "
                               "numbers") from None
    if frequencies.ndim != 1:
        raise TugwarInputError(f"frequencies have shape {frequencies.shape}; allowed: a one-dimensional array of "
                               "finite numbers")
    if not np.all(np.isfinite(frequencies)):
        bad = frequencies[~np.isfinite(frequencies)][0]
        raise TugwarInputError(f"frequency {bad} is not finite; allowed: a one-dimensional array of finite numbers")
    return frequencies


CHUNK_ELEMENTS = 1 << 18  # (motor, frequency, helix) cases per vectorized solve: work arrays of 2 MB each


def in_frequency_chunks(velocity_of, coefficients: MotorCoefficients, frequencies) -> np.ndarray:
    """(motors, frequencies) from ``velocity_of(coefficients, chunk)``, called on chunks of the
    frequencies of at most ``CHUNK_ELEMENTS`` (motor, frequency, helix) cases: a table of 1e6
    frequencies for motors of 64 helices (what the CLI allows) keeps its work arrays small (7.6 GB
    resident in one piece for five such motors; the same bytes in chunks)."""
    frequencies = np.asarray(frequencies, dtype=float)
    motors, width = coefficients.mask.shape
    step = max(1, CHUNK_ELEMENTS // (motors * width))
    velocity = np.empty((motors, frequencies.size))
    for start in range(0, frequencies.size, step):
        velocity[:, start:start + step] = velocity_of(coefficients, frequencies[start:start + step])
    return velocity


def _decoupled_chunk(coefficients: MotorCoefficients, frequencies: np.ndarray) -> np.ndarray:
    rates = mean_rotation_rate(frequencies[None, :, None], coefficients.critical_frequencies[:, None, :])
    return np.einsum("mn,mfn->mf", coefficients.propulsion, rates)


def decoupled_velocity(coefficients: MotorCoefficients, frequencies) -> np.ndarray:
    """<U_hat> of the decoupled model, Eq (31), shape (motors, frequencies)."""
    return in_frequency_chunks(_decoupled_chunk, coefficients, checked_frequencies(frequencies))


@dataclass(frozen=True)
class TransitionPoints:
    """Transition points (f_i, U_i) of one motor, sorted by increasing f_i (Eqs 28, 32).

    ``helix_order[i]`` is the index (0-based, file order) of the helix that steps out i-th.
    """

    frequencies: np.ndarray
    velocities: np.ndarray
    helix_order: np.ndarray
    propulsion: np.ndarray  # script-A in stepping-out order


def transition_points(coefficients: MotorCoefficients, row: int = 0) -> TransitionPoints:
    """Eq (32): U_i = (sum_j A_j) f_i - sum_{j<i} A_j sqrt(f_i^2 - f_j^2), helices sorted by f_i."""
    mask = coefficients.mask[row]
    critical = coefficients.critical_frequencies[row, mask]
    propulsion = coefficients.propulsion[row, mask]
    order = np.argsort(critical, kind="stable")
    f, a = critical[order], propulsion[order]
    earlier = np.tril(np.ones((f.size, f.size), dtype=bool), k=-1)  # j < i
    gaps = np.sqrt(np.clip(f[:, None] ** 2 - f[None, :] ** 2, 0.0, None)) * earlier
    velocities = a.sum() * f - gaps @ a
    return TransitionPoints(frequencies=f, velocities=velocities, helix_order=order, propulsion=a)


def crossover_frequency(points: TransitionPoints) -> float:
    """Eq (37): the zero f0 in (f2, f3) of a balanced (Eq 34) three-helix motor.

    Returns NaN when the motor has not three helices or the expression has no real root
    inside (f2, f3).
    """
    if points.frequencies.size != 3:
        return float("nan")
    (a1, a2, _), (f1, f2, f3) = points.propulsion, points.frequencies
    with np.errstate(divide="ignore", invalid="ignore"):
        square = (a1**2 * f1**2 - a2**2 * f2**2) / (a1**2 - a2**2)
    if not np.isfinite(square) or square <= 0:
        return float("nan")
    f0 = float(np.sqrt(square))
    return f0 if f2 < f0 < f3 else float("nan")


def balance_residual(coefficients: MotorCoefficients) -> np.ndarray:
    """sum_j A_j per motor: zero is the tug-of-war balance of Eq (34), no motion below f_1."""
    return coefficients.propulsion_sum


def balanced_turns(other_turns, other_radius, other_pitch_angle, radius, pitch_angle):
    """Eq (36) for a two-helix motor with equal drag: n_1 R_1^2 cos(theta_1) = n_2 R_2^2 cos(theta_2).

    Returns the number of turns this helix needs to balance the other one.
    """
    return other_turns * other_radius**2 * np.cos(other_pitch_angle) / (radius**2 * np.cos(pitch_angle))
