"""The coupled model, Eq (18), integrated in time for a whole batch of (motor, frequency) cases.

With the phase lags phi_i = f tau - Theta_i, Eq (18) becomes the autonomous system

    dphi/dtau = f - G sin(phi),     G = alpha^-1 diag(M_hat V_hat),

and the mean velocity is <U_hat> = sum_j A_j (f - <dphi_j/dtau>)  (Eq 23).

How the averages are made to converge
-------------------------------------
On the attractor the motion is a fixed point (all helices synchronous), a periodic orbit (one
helix slips) or quasi-periodic (several slip at incommensurate rates).  A plain time average of
such a signal converges only like 1/T.  We use the *weighted Birkhoff average*: the time average
weighted by the smooth bump w(s) = exp(-1 / (s (1 - s))) over the window s = (t - t0) / T in
(0, 1).  For periodic and quasi-periodic (Diophantine) motion it converges faster than any power
of T (Das, Saiki, Sander & Yorke, "Quantitative quasiperiodicity", Nonlinearity 30, 2017), and
the bump also suppresses what is left of the transient at the window's start.

Each case gets a first window sized from the decoupled model: enough slip cycles of its slowest
slipping helix, enough relaxation time of its slowest locked one, and enough of the slowest beat
between two slipping helices (they beat at the difference of their lag rates).  The error
estimate is the difference between the bump averages over the whole window and over its second
half.  The decoupled guess can be off, most of all near a critical frequency, where the slip
period diverges, so a window is accepted only if

- every helix has slipped ``min_cycles`` times in it, or is locked: no slip, and a mean lag rate
  far below what a helix crawling through a slip bottleneck must have (Adler: a bottleneck
  approached with stiffness kappa = f_c cos(phi) > 0 has dphi/dtau >= kappa^2 / (2 f_c));
- it spans ``BEAT_CYCLES`` periods of the slowest beat between the *measured* lag rates;
- the whole-window and second-half averages agree to the tolerance.

Otherwise the next window is twice as long (or as long as the beat asks).  Every case has its
own RK4 step, scaled to the fastest rate its phases can reach, and finished cases leave the
batch, so the cost goes where the dynamics are slow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tugwar_ros.model.coefficients import MotorCoefficients

TWO_PI = 2.0 * np.pi
# first-window sizing, in slip cycles, relaxation times (e-folds) and beat periods; warm-up
# before the first window as a fraction of it
SLIP_CYCLES, RELAX, BEAT_CYCLES, WARM = 8, 25.0, 2.0, 0.5


@dataclass(frozen=True)
class CoupledResult:
    """Mean velocities of the coupled model, shape (motors, frequencies).

    Attributes:
        velocity: <U_hat>.
        error: estimated absolute error of ``velocity``: the difference between the weighted
            averages over the whole final window and over its second half.
        converged: False where ``max_steps`` ran out before a window passed.
        rotation_rates: <dTheta_i/dtau>, shape (motors, frequencies, helices); padded slots 0.
        steps: RK4 steps spent per case.
    """

    velocity: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    rotation_rates: np.ndarray
    steps: np.ndarray


def phase_rates(gain, correction, propulsion, frequency, phase_lag):
    """dphi/dtau = f - G sin(phi), Eq (18) in phase-lag form, all arrays (B, N) but f (B, 1).

    G = alpha^-1 diag(M V) is applied in its rank-one form (see ``MotorCoefficients``):
    G x = g*x - c (A . (g*x)) with x = sin(phi).
    """
    torque = gain * np.sin(phase_lag)
    return frequency - torque + correction * np.einsum("bn,bn->b", propulsion, torque)[:, None]


def helix_rates(response: np.ndarray, field_phase, helix_angle: np.ndarray) -> np.ndarray:
    """dTheta/dtau = G sin(field_phase - Theta), Eq (18) solved for the rates, (B, N).

    ``field_phase`` is the field's angle psi(tau), scalar or (B,): this form drives a time-domain
    simulation by an arbitrary field history.
    """
    lag = np.asarray(field_phase, dtype=float)[..., None] - helix_angle
    return np.einsum("bij,bj->bi", response, np.sin(lag))


def locking_frequency(coefficients: MotorCoefficients) -> np.ndarray:
    """The coupled model's first transition, exactly: the largest |f| at which every helix turns
    with the field, per motor.

    A synchronous state of Eq (18) has dTheta_i/dtau = f for all i, i.e. M_i V_i sin(phi_i) =
    f sum_k alpha_ik, which exists while |f sum_k alpha_ik| <= M_i V_i for every helix.  The
    decoupled model's f_1 (Eq 28) drops the off-diagonal alpha_ik.
    """
    row_sums = np.abs(np.where(coefficients.mask, coefficients.coupling.sum(axis=2), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):  # padded slots: 0 / 0, masked out
        limits = np.where(coefficients.mask, coefficients.torque / row_sums, np.inf)
    return limits.min(axis=1)


def bump(s: np.ndarray) -> np.ndarray:
    """exp(-1 / (s (1 - s))) inside (0, 1), zero outside: the Birkhoff averaging weight.

    Where s (1 - s) < 1e-3 the weight is below exp(-1000), zero in double precision anyway.
    """
    return np.exp(-1.0 / np.maximum(s * (1.0 - s), 1e-3))


class _Batch:
    """RK4 state and window sums of the cases still running; compacted as cases finish."""

    def __init__(self, gain, correction, propulsion, mask, frequency, dt, window, lock_threshold, index):
        count, width = propulsion.shape
        self.gain, self.correction = gain, correction
        self.propulsion, self.mask, self.frequency = propulsion, mask, frequency
        self.dt, self.window, self.lock_threshold, self.index = dt, window, lock_threshold, index
        self.drive = np.where(mask, frequency[:, None], 0.0)  # padded slots stay still
        self.own_gain = np.where(mask, gain - correction * propulsion * gain, 1.0)  # G_jj
        self.time = np.zeros(count)
        self.phase = np.zeros((count, width))  # every helix starts aligned with the field
        self.rate = self.rhs(self.phase)
        self.window_level = np.zeros((count, width))
        self.steps = np.zeros(count, dtype=np.int64)
        self.window_start = WARM * window  # let the transient go first
        self.full_sum, self.half_sum = np.zeros((count, width)), np.zeros((count, width))
        self.full_weight, self.half_weight = np.zeros(count), np.zeros(count)

    def rhs(self, phase):
        return phase_rates(self.gain, self.correction, self.propulsion, self.drive, phase)

    def restart(self, which, factor):
        """Start a new window ``factor`` (scalar or per case) times longer for the cases in ``which``."""
        self.window = np.where(which, factor * self.window, self.window)
        self.window_start = np.where(which, self.time, self.window_start)
        self.window_level = np.where(which[:, None], self.level(), self.window_level)
        for total in (self.full_sum, self.half_sum, self.full_weight, self.half_weight):
            total[which] = 0

    def level(self):
        """Lag phases in whole turns: their change over a window counts the slips in it."""
        return np.floor(self.phase / TWO_PI)

    def keep(self, which):
        for name, value in list(vars(self).items()):
            if isinstance(value, np.ndarray) and value.shape[:1] == which.shape:
                setattr(self, name, value[which])

    def advance(self, steps: int):
        """``steps`` classic RK4 steps for every case, accumulating the window sums."""
        dt = self.dt[:, None]
        for _ in range(steps):
            phase, rate = self.phase, self.rate
            k2 = self.rhs(phase + 0.5 * dt * rate)
            k3 = self.rhs(phase + 0.5 * dt * k2)
            k4 = self.rhs(phase + dt * k3)
            increment = dt / 6.0 * (rate + 2.0 * k2 + 2.0 * k3 + k4)
            self.phase = phase + increment
            self.rate = self.rhs(self.phase)
            # weight each step's own increment (not the right-hand side at a point): a locked
            # phase of the discrete trajectory then averages to zero, free of the O(h^4) drift
            offset = (self.time + 0.5 * self.dt - self.window_start) / self.window
            self.time = self.time + self.dt
            full, half = bump(offset), bump(2.0 * offset - 1.0)
            self.full_sum += full[:, None] * increment
            self.half_sum += half[:, None] * increment
            self.full_weight += full
            self.half_weight += half
        self.steps += steps

    def verdict(self, min_cycles: int):
        """Lag-rate estimates (full window, second half) and whether the window may be trusted."""
        with np.errstate(invalid="ignore", divide="ignore"):
            full = self.full_sum / (self.full_weight * self.dt)[:, None]
            half = self.half_sum / (self.half_weight * self.dt)[:, None]
        crossings = np.abs(self.level() - self.window_level)
        slipped = crossings >= min_cycles
        # A helix that did not slip is either locked or crawling through a slip bottleneck.  In
        # the Adler picture dphi/dtau = f - f_c sin(phi), a bottleneck approached with stiffness
        # kappa = f_c cos(phi) > 0 has dphi/dtau >= kappa^2 / (2 f_c), while a locked helix only
        # relaxes towards zero mean rate: call it locked when its mean rate is far below that
        # bound and too small to bias U_hat.
        stiffness = self.own_gain * np.cos(self.phase)
        bottleneck_rate = stiffness**2 / (2.0 * self.own_gain)
        locked = ((crossings == 0) & (stiffness > 0) & (np.abs(full) <= 0.01 * bottleneck_rate)
                  & (np.abs(self.propulsion * full) <= self.lock_threshold))
        # At a critical frequency itself the ghost of the locked state has no stiffness and the
        # slip may never come.  A helix whose lag rate stays below delta in a bottleneck has a
        # mean lag rate of at most sqrt(2 f_c delta) (Adler), so whether it slips or not cannot
        # move U_hat by more than |A_j| sqrt(2 f_c delta): accept it when that is negligible.
        harmless = (crossings == 0) & (
            np.abs(self.propulsion) * np.sqrt(2.0 * self.own_gain * np.abs(full)) <= self.lock_threshold)
        locked = locked | harmless
        trusted = np.all(~self.mask | slipped | locked, axis=1)
        # Two helices slipping at different mean rates beat at their difference frequency; the
        # average has converged only over several beat periods.  Rates equal to rounding are
        # mutually locked and do not beat.
        moving = self.mask & ~locked
        with np.errstate(invalid="ignore"):
            beat = np.abs(full[:, :, None] - full[:, None, :])
        scale = np.abs(full).max(axis=1)[:, None, None]
        beating = moving[:, :, None] & moving[:, None, :] & (beat > 1e-7 * scale)
        slowest_beat = np.where(beating, beat, np.inf).min(axis=(1, 2))
        needed = BEAT_CYCLES * TWO_PI / slowest_beat
        return full, half, trusted, needed


def coupled_velocity(
    coefficients: MotorCoefficients,
    frequencies,
    *,
    tolerance: float = 2e-4,
    step: float = 0.8,
    min_cycles: int = 4,
    max_steps: int = 200_000,
    chunk: int = 16,
) -> CoupledResult:
    """<U_hat> of the coupled model (Eqs 18, 23) for every motor at every frequency.

    Args:
        coefficients: the batch of motors (:func:`~tugwar_ros.model.coefficients.motor_coefficients`).
        frequencies: nondimensional frequencies f = omega_h / Omega, any sign, shape (F,).
        tolerance: target absolute error in U_hat per case.
        step: RK4 step as the largest phase advance per step, rad.
        min_cycles: slip cycles a slipping helix must complete in an accepted window.
        max_steps: per case; a case still open then is returned with ``converged`` False.
        chunk: steps between convergence checks.

    Returns:
        :class:`CoupledResult`.  U(-f) = -U(f) holds exactly: each |f| is integrated once.
    """
    frequencies = np.asarray(frequencies, dtype=float)
    if frequencies.ndim != 1 or not np.all(np.isfinite(frequencies)):
        raise ValueError("frequencies must be a one-dimensional array of finite numbers")
    motors, width = coefficients.propulsion.shape
    shape = (motors, frequencies.size)
    motor_of, frequency_of = (a.ravel() for a in np.meshgrid(np.arange(motors), np.arange(frequencies.size),
                                                              indexing="ij"))
    magnitude = np.abs(frequencies[frequency_of])
    # Below the locking frequency the synchronous state exists and is stable: every helix turns with
    # the field and <U_hat> = f sum_j A_j exactly (Eq 33).  It is the state a lab reaches by raising
    # the frequency from rest, and it needs no integration.  f = 0: nothing turns.
    synchronous = magnitude <= locking_frequency(coefficients)[motor_of]
    index = np.flatnonzero(~synchronous)
    flat = {name: np.zeros(motors * frequencies.size) for name in ("velocity", "error", "steps")}
    flat_converged = np.ones(motors * frequencies.size, dtype=bool)
    flat_rates = np.zeros((motors * frequencies.size, width))
    locked = np.flatnonzero(synchronous)
    flat["velocity"][locked] = magnitude[locked] * coefficients.propulsion_sum[motor_of[locked]]
    flat_rates[locked] = np.where(coefficients.mask[motor_of[locked]], magnitude[locked, None], 0.0)
    motor_of, magnitude = motor_of[index], magnitude[index]

    response = coefficients.response[motor_of]
    propulsion = coefficients.propulsion[motor_of]
    mask = coefficients.mask[motor_of]
    critical = coefficients.critical_frequencies[motor_of]
    # First window from the decoupled picture (Adler): a helix above its critical frequency slips
    # at the lag rate nu = sqrt(f^2 - f_c^2), one below relaxes at sqrt(f_c^2 - f^2); two slipping
    # helices beat at |nu_i - nu_k|.  The window covers enough of each of these time scales.
    above = mask & (magnitude[:, None] > critical)
    gap = np.sqrt(np.abs(magnitude[:, None] ** 2 - critical**2))
    gap = np.maximum(gap, 1e-3 * np.maximum(magnitude[:, None], critical))
    slip_time = np.where(above, SLIP_CYCLES * TWO_PI / gap, 0.0).max(axis=1)
    relax_time = np.where(mask & ~above, RELAX / gap, 0.0).max(axis=1)
    beat = np.abs(gap[:, :, None] - gap[:, None, :])
    beating = above[:, :, None] & above[:, None, :] & (beat > 1e-3 * magnitude[:, None, None])
    beat_time = BEAT_CYCLES * TWO_PI / np.where(beating, beat, np.inf).min(axis=(1, 2))
    window = np.clip(np.maximum.reduce([slip_time, relax_time, beat_time]), 8 * TWO_PI / magnitude, 2e3)
    rate_bound = magnitude + np.abs(response).sum(axis=2).max(axis=1)
    lock_threshold = tolerance / (2.0 * mask.sum(axis=1, keepdims=True))  # per helix, in U_hat
    batch = _Batch(coefficients.isolated_gain[motor_of], coefficients.correction[motor_of], propulsion, mask,
                   magnitude, step / rate_bound, window, lock_threshold, index)

    while batch.index.size:
        batch.advance(chunk)
        window_over = batch.time >= batch.window_start + batch.window
        if not window_over.any():
            continue
        full, half, trusted, needed = batch.verdict(min_cycles)
        velocity = np.einsum("bn,bn->b", batch.propulsion, batch.frequency[:, None] - full)
        error = np.abs(np.einsum("bn,bn->b", batch.propulsion, full - half))
        long_enough = batch.window >= needed
        passed = window_over & trusted & long_enough & (error <= tolerance)
        exhausted = window_over & ~passed & (batch.steps >= max_steps)
        done = passed | exhausted
        if done.any():
            target = batch.index[done]
            flat["velocity"][target] = velocity[done]
            flat["error"][target] = np.where(trusted[done], error[done], np.inf)
            flat["steps"][target] = batch.steps[done]
            flat_converged[target] = passed[done]
            flat_rates[target] = np.where(batch.mask[done], batch.frequency[done, None] - full[done], 0.0)
        again = window_over & ~done
        batch.restart(again, np.clip(needed / batch.window, 2.0, 64.0))
        if done.any():
            batch.keep(~done)

    sign = np.sign(frequencies)[None, :]
    return CoupledResult(
        velocity=flat["velocity"].reshape(shape) * sign,  # U(-f) = -U(f)
        error=flat["error"].reshape(shape),
        converged=flat_converged.reshape(shape),
        rotation_rates=flat_rates.reshape(shape + (width,)) * sign[:, :, None],
        steps=flat["steps"].reshape(shape).astype(np.int64),
    )
