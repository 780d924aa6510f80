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
# beats k . nu with |k|_1 up to this order are resolved; a combination is a beat once it exceeds
# this many times its own uncertainty
COMBINATION_ORDER, BEAT_CLEARANCE = 5, 3.0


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
    return frequency - torque + correction * _row_dot(propulsion, torque)[:, None]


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


def _row_dot(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """sum_n left[b, n] right[b, n], added column by column: each row's sum is the same whatever
    else shares the batch (einsum and matmul may pick a summation order by array shape)."""
    product = left * right
    total = product[:, 0].copy()
    for column in range(1, product.shape[1]):
        total += product[:, column]
    return total


def combination_vectors(width: int, order: int = COMBINATION_ORDER) -> np.ndarray:
    """Integer vectors k over ``width`` helices with at least two non-zero entries, |k|_1 <= order
    and first non-zero entry positive, shape (K, width): the beats k . nu between slip rates
    nu (p:q between two helices, p:q:r between three, ...) that an average must resolve."""
    axes = [np.arange(-order, order + 1)] * width
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, width)
    norm = np.abs(grid).sum(axis=1)
    nonzero = (grid != 0).sum(axis=1)
    first = grid[np.arange(grid.shape[0]), np.argmax(grid != 0, axis=1)]
    return grid[(norm <= order) & (nonzero >= 2) & (first > 0)].astype(float)


class _Batch:
    """RK4 state and window sums of the cases still running; compacted as cases finish.

    Every quantity is per case (row): a case's arithmetic never mixes with another's, so its
    result does not depend on which cases share the batch.
    """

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
        self.sums = np.zeros((count, 3, width))  # weighted increments: whole window, first, second half
        self.weights = np.zeros((count, 3))
        # the shadow: the same case at twice the step, for Richardson's estimate of the step's bias
        self.shadow_phase, self.shadow_rate = self.phase.copy(), self.rate.copy()
        self.shadow_sum, self.shadow_weight = np.zeros((count, width)), np.zeros(count)

    def rhs(self, phase):
        return phase_rates(self.gain, self.correction, self.propulsion, self.drive, phase)

    def restart(self, which, factor, refine):
        """Start a new window ``factor`` (per case) times longer, with step ``refine``, for the cases
        in ``which``; the shadow starts again from the main trajectory."""
        self.window = np.where(which, factor * self.window, self.window)
        self.window_start = np.where(which, self.time, self.window_start)
        self.window_level = np.where(which[:, None], self.level(), self.window_level)
        self.sums[which] = 0
        self.weights[which] = 0
        self.dt = np.where(which, refine, self.dt)
        self.shadow_phase = np.where(which[:, None], self.phase, self.shadow_phase)
        self.shadow_rate = np.where(which[:, None], self.rate, self.shadow_rate)
        self.shadow_sum[which] = 0
        self.shadow_weight[which] = 0

    def level(self):
        """Lag phases in whole turns: their change over a window counts the slips in it."""
        return np.floor(self.phase / TWO_PI)

    def keep(self, which):
        for name, value in list(vars(self).items()):
            if isinstance(value, np.ndarray) and value.shape[:1] == which.shape:
                setattr(self, name, value[which])

    @staticmethod
    def _rk4(rhs, phase, rate, dt):
        """One classic RK4 step: the increment (rate = rhs(phase) is known already)."""
        k2 = rhs(phase + 0.5 * dt * rate)
        k3 = rhs(phase + 0.5 * dt * k2)
        k4 = rhs(phase + dt * k3)
        return dt / 6.0 * (rate + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, steps: int):
        """``steps`` (even) classic RK4 steps for every case and half as many for its shadow at twice
        the step, accumulating the window sums."""
        dt = self.dt[:, None]
        # the bump weights of the coming steps, at each step's midpoint, for the whole window
        # and its two halves: (B, 3, steps)
        offset = (self.time[:, None] + (np.arange(steps) + 0.5) * dt - self.window_start[:, None]) \
            / self.window[:, None]
        weight = np.stack([bump(offset), bump(2.0 * offset), bump(2.0 * offset - 1.0)], axis=1)
        shadow_weight = bump(0.5 * (offset[:, 0::2] + offset[:, 1::2]))
        for k in range(steps):
            increment = self._rk4(self.rhs, self.phase, self.rate, dt)
            self.phase = self.phase + increment
            self.rate = self.rhs(self.phase)
            # weight each step's own increment (not the right-hand side at a point): a locked
            # phase of the discrete trajectory then averages to zero, free of the O(h^4) drift
            self.sums += weight[:, :, k, None] * increment[:, None, :]
            if k % 2:
                increment = self._rk4(self.rhs, self.shadow_phase, self.shadow_rate, 2.0 * dt)
                self.shadow_phase = self.shadow_phase + increment
                self.shadow_rate = self.rhs(self.shadow_phase)
                self.shadow_sum += shadow_weight[:, k // 2, None] * increment
        self.weights += weight.sum(axis=2)
        self.shadow_weight += shadow_weight.sum(axis=1)
        self.time = self.time + steps * self.dt
        self.steps += steps

    def verdict(self, min_cycles: int, combinations: np.ndarray):
        """Lag-rate estimates and their uncertainty, whether the window may be trusted, and the
        window the slowest resolved beat asks for."""
        with np.errstate(invalid="ignore", divide="ignore"):
            full, first, second = (self.sums / (self.weights * self.dt[:, None])[:, :, None]).transpose(1, 0, 2)
        # The two halves are averaged independently; their difference bounds the error of each,
        # and the whole-window average converges faster than either (Birkhoff weighting).
        uncertainty = np.abs(first - second)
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
        # Slipping helices beat at every combination k . nu of their mean lag rates with small
        # integers (near p:q the slow beat is p nu_i - q nu_k, not nu_i - nu_k); the average has
        # converged only over several periods of the slowest.  A combination counts as a beat
        # once it stands clear of its own uncertainty; one that stays within rounding of zero is
        # a mutual lock (a weak helix dragged along by a strong one, a p:q lock) and does not beat.
        moving = self.mask & ~locked
        involved = (np.abs(combinations)[None, :, :] > 0) & ~moving[:, None, :]  # (B, K, N)
        valid = ~involved.any(axis=2)
        with np.errstate(invalid="ignore"):
            beat = np.abs(np.where(moving, full, 0.0) @ combinations.T)
            spread = np.where(moving, uncertainty, 0.0) @ np.abs(combinations).T
        scale = np.abs(np.where(moving, full, 0.0)).max(axis=1)[:, None]
        resolved = valid & (beat > BEAT_CLEARANCE * spread) & (beat > 1e-8 * scale)
        slowest_beat = np.where(resolved, beat, np.inf).min(axis=1, initial=np.inf)
        needed = BEAT_CYCLES * TWO_PI / slowest_beat
        # RK4's bias of a mean rate goes as dt^4 (measured: halving the step divides it by 16), so
        # the shadow at 2 dt has 16 times the bias of the main run: Richardson's estimate
        with np.errstate(invalid="ignore", divide="ignore"):
            shadow = self.shadow_sum / (self.shadow_weight * 2.0 * self.dt)[:, None]
        bias = (full - shadow) / 15.0
        return full, uncertainty, bias, trusted, needed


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
        chunk: steps between convergence checks, rounded up to an even number (the shadow takes
            one step of twice the length for every two).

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

    combinations = combination_vectors(width)
    chunk = max(2, chunk + chunk % 2)
    while batch.index.size:
        batch.advance(chunk)
        window_over = batch.time >= batch.window_start + batch.window
        if not window_over.any():
            continue
        full, uncertainty, bias, trusted, needed = batch.verdict(min_cycles, combinations)
        # the reported rates are Richardson-extrapolated (the dt^4 bias removed); the error
        # estimate still counts the bias of the un-extrapolated run in full
        rates = full - bias
        velocity = _row_dot(batch.propulsion, batch.frequency[:, None] - rates)
        # each helix's rate uncertainty counts in full: rates that err together (a mutual lock)
        # must not cancel in the estimate
        averaging_error = _row_dot(np.abs(batch.propulsion), uncertainty)
        step_error = _row_dot(np.abs(batch.propulsion), np.abs(bias))
        error = averaging_error + step_error
        long_enough = batch.window >= needed
        resolvable = batch.steps + needed / batch.dt <= max_steps  # the beat fits the budget
        passed = window_over & trusted & long_enough & (error <= tolerance)
        exhausted = window_over & ~passed & ((batch.steps >= max_steps) | (trusted & ~resolvable))
        done = passed | exhausted
        if done.any():
            target = batch.index[done]
            flat["velocity"][target] = velocity[done]
            honest = trusted[done] & long_enough[done]
            flat["error"][target] = np.where(honest, error[done], np.inf)
            flat["steps"][target] = batch.steps[done]
            flat_converged[target] = passed[done]
            flat_rates[target] = np.where(batch.mask[done], batch.frequency[done, None] - rates[done], 0.0)
        again = window_over & ~done
        # a step whose bias alone takes half the tolerance is halved
        refine = np.where(trusted & (step_error > 0.5 * tolerance), 0.5 * batch.dt, batch.dt)
        batch.restart(again, np.clip(np.where(trusted, needed, 0.0) / batch.window, 2.0, 64.0), refine)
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
