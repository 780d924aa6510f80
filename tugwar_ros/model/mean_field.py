"""The mean-field closure of the coupled model, Eq (18): closed form, close to its integration.

The coupling of Eq (18) runs through one scalar, the motor's velocity.  With the torque balance of
each helix and the force-free motor (Eqs 12, 13, 23),

    M_i V_i sin(phi_i) = B_i U + D_i dTheta_i/dtau,      U = sum_j A_j dTheta_j/dtau,

so dTheta_i/dtau = g_i sin(phi_i) + beta_i U with g_i = M_i V_i / D_i and beta_i = -B_i / D_i.
Split U into the helix's own share and the others', U = A_i dTheta_i/dtau + U_-i: the own share
is kept exactly, and U_-i(tau) is replaced by its mean (the closure).  Each helix is then an
Adler oscillator (Eq 9),

    dphi_i/dtau = a_i - b_i sin(phi_i),   a_i = f - beta_i <U_-i> / k_i,   b_i = g_i / k_i,
    k_i = 1 - beta_i A_i,

with b_i = M_i V_i / alpha_ii, the critical frequency of Eq (28), and the mean slip
s_i = sign(a_i) sqrt(a_i^2 - b_i^2) above it (0 when locked).  <dTheta_i/dtau> = f - s_i and
<U_-i> = <U> - A_i (f - s_i), so a_i = c_i - d_i s_i with c_i = f - beta_i (<U> - A_i f) / k_i
and d_i = beta_i A_i / k_i, and s_i solves (1 - d_i^2) s^2 + 2 c_i d_i s - (c_i^2 - b_i^2) = 0.
What is left is one scalar equation per (motor, frequency),

    h(U) = U - sum_i A_i (f - s_i(U)) = 0,

solved by Newton's method kept inside a bracket (bisection where a step would leave it).

Limits: without the others' share (U_-i = 0) this is the decoupled model, Eq (31); a single helix
is Eq (9) exactly; while every helix is locked, U is constant and the closure is exact, so the
first transition is the coupled model's locking frequency (``coupled.locking_frequency``).  What
it leaves out is the fluctuation of U_-i while a helix slips, largest just above a step-out.
Against the integrated Eq (18) (``bench/bench_model.py --parts mean-field``): on the random test
family (2-4 helices) its rms error is a median 4.5e-4 of each motor's peak |U| (Eq 31: 3e-2); on
fabricated tug-of-war motors 4e-3 (Eq 31: 5.5e-2); microseconds a case against 0.6 ms.
``test/test_mean_field.py`` holds the limits, the equations at the solution and the accuracy.
"""

from __future__ import annotations

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.analytic import TINY_FREQUENCY, checked_frequencies, in_frequency_chunks
from tugwar_ros.model.coefficients import MotorCoefficients

NEWTON_STEPS = 12  # quadratic convergence from the locked guess: 8 reach round-off on the random family


def torque_feedback(coefficients: MotorCoefficients) -> np.ndarray:
    """beta_i = -B_i / D_i, (M, N): how the motor's velocity U drives each helix's rotation.

    From ``correction`` c = (B / D) / (1 + A . (B / D)) (Sherman-Morrison, see MotorCoefficients):
    B / D = c / (1 - A . c).
    """
    propulsion = np.where(coefficients.mask, coefficients.propulsion, 0.0)
    correction = np.where(coefficients.mask, coefficients.correction, 0.0)
    return -correction / (1.0 - np.einsum("mn,mn->m", propulsion, correction))[:, None]


def _closure_terms(feedback, propulsion):
    """(k_i, d_i, |A_i| / (1 - |d_i|), Q) of the closure, or one line when it does not hold (padded slots 0)."""
    own = 1.0 - feedback * propulsion  # k_i
    share = feedback * propulsion / own  # d_i >= 0: beta_i A_i = B_i^2 / (D_i sum A) (Eqs 19-24)
    if np.any(np.abs(share) >= 0.5):
        raise TugwarInputError("mean-field model: a helix's own coupling beta_i A_i reaches 1/3 (drag ratio near 0?); "
                               "allowed: below 1/3, or use the coupled model")
    # |s_i| <= |c_i| / (1 - d_i) and |c_i| <= |f| (1 + d_i) + |beta_i / k_i| |U|, so |sum_i A_i (f - s_i)| <=
    # P + Q |U|: with Q < 1 the root lies in [-P / (1 - Q), P / (1 - Q)] and h changes sign there
    weight = np.abs(propulsion) / (1.0 - np.abs(share))
    gain_of_u = (weight * np.abs(feedback / own)).sum(axis=-1)
    if np.any(gain_of_u >= 1.0):
        raise TugwarInputError("mean-field model: the helices' coupling through the motor's velocity is too strong "
                               "for the closure (sum |A_i beta_i| / ((1 - d_i) k_i) >= 1); use the coupled model")
    return own, share, weight, gain_of_u


def check_closure(coefficients: MotorCoefficients) -> None:
    """The closure's conditions on the motors alone (what :func:`mean_field_velocity` checks first at any
    frequency): one line when a motor's coupling is too strong for it."""
    mask = coefficients.mask
    _closure_terms(np.where(mask, torque_feedback(coefficients), 0.0), np.where(mask, coefficients.propulsion, 0.0))


def helix_slip(velocity, frequency, feedback, own, share, critical):
    """Each helix's mean slip s_i and ds_i/dU, given the motor's mean velocity ``velocity`` (...,).

    ``frequency`` broadcasts against ``velocity`` with a trailing helix axis added; ``feedback``
    beta_i, ``own`` k_i = 1 - beta_i A_i, ``share`` d_i = beta_i A_i / k_i and ``critical``
    b_i = g_i / k_i (Eq 28) are (..., N), fixed over the Newton steps.
    """
    drive = frequency - feedback * velocity[..., None] / own + share * frequency  # c_i
    size = np.abs(drive)
    slipping = size > critical
    root = np.sqrt(np.clip((drive * share) ** 2 + (1.0 - share**2) * (drive**2 - critical**2), 0.0, None))
    tiny = slipping & (size < TINY_FREQUENCY)
    if np.any(tiny):  # the squares underflow below |c| ~ 1e-154 (a slipping helix has |c| > b >= 0):
        #   there |c| sqrt(d^2 + (1 - d^2)(1 - b/|c|)(1 + b/|c|)); elsewhere the square form, to the bit
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(tiny, critical / size, 1.0)
        scaled = size * np.sqrt(np.clip(share**2 + (1.0 - share**2) * (1.0 - ratio) * (1.0 + ratio), 0.0, None))
        root = np.where(tiny, scaled, root)
    slip = np.where(slipping, np.sign(drive) * (root - size * share) / (1.0 - share**2), 0.0)
    lag_rate = drive - share * slip  # a_i
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(slipping, lag_rate / (slip * (1.0 - share**2) + drive * share), 0.0)  # ds/dc
    return slip, slope * (-feedback / own)  # dc/dU = -beta / k


def mean_field_rates(frequencies, gain, feedback, propulsion, mask) -> np.ndarray:
    """<dTheta_i/dtau> of the closure, shape (..., N), at nondimensional ``frequencies`` (...,).

    ``gain`` (g_i = M_i V_i / D_i), ``feedback`` (beta_i) and ``propulsion`` (A_i) are (..., N)
    and broadcast against ``frequencies[..., None]``; ``mask`` marks the real helices.  A helix
    whose torque is s x another's steps out at s x its f_i: pass scaled gains to explore deviations.
    """
    frequency = np.asarray(frequencies, dtype=float)[..., None]
    propulsion = np.where(mask, propulsion, 0.0)
    gain = np.where(mask, gain, 0.0)
    feedback = np.where(mask, feedback, 0.0)
    own, share, weight, gain_of_u = _closure_terms(feedback, propulsion)
    critical = gain / own  # b_i, Eq (28)
    reach = (weight * 2.0 * np.abs(frequency)).sum(axis=-1)  # P = sum_i |A_i| (|f| + |f| (1 + d_i) / (1 - d_i))
    high = reach / (1.0 - gain_of_u)
    shape = np.broadcast_shapes(frequency.shape, gain.shape, propulsion.shape, feedback.shape)[:-1]
    high = np.broadcast_to(high, shape).copy()
    low = -high
    velocity = np.broadcast_to(frequency[..., 0] * propulsion.sum(axis=-1), shape).copy()  # every helix locked
    for _ in range(NEWTON_STEPS):
        slip, slope = helix_slip(velocity, frequency, feedback, own, share, critical)
        residual = velocity - (propulsion * (frequency - slip)).sum(axis=-1)
        derivative = 1.0 + (propulsion * slope).sum(axis=-1)
        low = np.where(residual < 0, velocity, low)
        high = np.where(residual > 0, velocity, high)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = velocity - residual / derivative
        inside = np.isfinite(newton) & (newton > low) & (newton < high)
        velocity = np.where(residual == 0, velocity, np.where(inside, newton, 0.5 * (low + high)))
    slip, _ = helix_slip(velocity, frequency, feedback, own, share, critical)
    return np.where(mask, frequency - slip, 0.0)


def _helix_rates(coefficients: MotorCoefficients, frequencies: np.ndarray) -> np.ndarray:
    return np.sign(frequencies)[None, :, None] * mean_field_rates(
        np.abs(frequencies)[None, :], coefficients.isolated_gain[:, None], torque_feedback(coefficients)[:, None],
        coefficients.propulsion[:, None], coefficients.mask[:, None])


def mean_field_helix_rates(coefficients: MotorCoefficients, frequencies) -> np.ndarray:
    """The helices' <dTheta_i/dtau> of the closure, (motors, frequencies, N); padded slots 0.

    U(-f) = -U(f) exactly: each |f| is solved once.
    """
    return _helix_rates(coefficients, checked_frequencies(frequencies))


def _velocity_chunk(coefficients: MotorCoefficients, frequencies: np.ndarray) -> np.ndarray:
    propulsion = np.where(coefficients.mask, coefficients.propulsion, 0.0)
    return np.einsum("mn,mfn->mf", propulsion, _helix_rates(coefficients, frequencies))


def mean_field_velocity(coefficients: MotorCoefficients, frequencies) -> np.ndarray:
    """<U_hat> of the closure, (motors, frequencies): Eq (23) over :func:`mean_field_helix_rates`,
    solved in bounded chunks of the frequencies (:func:`~.analytic.in_frequency_chunks`; only the
    velocities are kept)."""
    return in_frequency_chunks(_velocity_chunk, coefficients, checked_frequencies(frequencies))
