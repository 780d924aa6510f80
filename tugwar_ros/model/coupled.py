"""The coupled model, Eq (18), integrated in time for a whole batch of (motor, frequency) cases.

With the phase lags phi_i = f tau - Theta_i, Eq (18) becomes the autonomous system

    dphi/dtau = f - G sin(phi),     G = alpha^-1 diag(M_hat V_hat),

and the mean velocity is <U_hat> = sum_j A_j (f - <dphi_j/dtau>)  (Eq 23).

How the averages are made to converge
-------------------------------------
On the attractor the motion is a fixed point (all helices synchronous), a periodic orbit (one
helix slips, or several slip locked to each other) or quasi-periodic (several slip at
incommensurate rates).  A plain time average converges only like 1/T.  We use the *weighted
Birkhoff average*: the time average weighted by the smooth bump w(s) = exp(-1 / (s (1 - s))) over
the window s = (t - t0) / T in (0, 1).  For periodic and quasi-periodic (Diophantine) motion it
converges faster than any power of T (Das, Saiki, Sander & Yorke, "Quantitative
quasiperiodicity", Nonlinearity 30, 2017), and the bump also suppresses what is left of the
transient at the window's start.

Each case gets a first window sized from the decoupled model: enough slip cycles of its slowest
slipping helix, enough relaxation time of its slowest locked one, and enough of the slowest beat
between two slipping helices.  Over the window three bump averages are kept: over the whole
window and over each of its halves, independently.  The error estimate has two parts:

- averaging: how far the whole-window average is from either half's, helix by helix, weighted
  by |A_j| (the whole-window average converges faster than either half, so its distance from a
  half is about that half's error; not the halves' difference, which on a periodic orbit of 2n
  periods per window compares two averages n periods apart, with the same error);
- the step: the integrator is Dormand-Prince 5(4) at a fixed step per window.  Local errors
  accumulate along the phases (across them they relax onto the attractor), so the bump-weighted
  mean of the embedded fourth-order solution's local errors per unit time is that solution's
  drift from the fifth-order one: its bias of each mean rate, and an estimate from above of the
  fifth-order run's (which is reported).  It holds in the asymptotic regime: no step advances a
  phase by more than ``MAX_ADVANCE`` rad (at 2.5 rad it fell short 5x on the random family).
  (RK4 with a shadow run at twice the step for Richardson's estimate would spend a third of its
  work on the shadow, and need the shadow's stability and asymptotic regime at twice the step.)

The decoupled guess can be off, most of all near a critical frequency, where the slip period
diverges, so a window is accepted only if

- every helix has slipped ``min_cycles`` times in it, or is locked: no slip, and a mean lag rate
  far below what a helix crawling through a slip bottleneck must have (Adler: a bottleneck
  approached with stiffness kappa = f_c cos(phi) > 0 has dphi/dtau >= kappa^2 / (2 f_c));
- it spans ``BEAT_CYCLES`` periods of the slowest beat k . nu between the *measured* lag rates nu,
  over every small-integer combination k with |k|_1 <= ``COMBINATION_ORDER``, and two-helix ones
  up to ``PAIR_ORDER`` (near p:q the slow beat is p nu_i - q nu_k, not nu_i - nu_k; a window
  shorter than that beat has halves that can agree with the whole and still be wrong together;
  over one beat period each half sees another half of it);
- the estimate is within the tolerance.

Otherwise the next window is twice as long (or as long as the beat asks), and a step whose bias
alone takes half the tolerance is halved.  A window that would not fit in ``max_steps`` is not
started: the case is returned unconverged.

Every case is integrated with its own step and window by a compiled loop (numba) that runs up to
eight cases side by side, each to the end of its window (see :mod:`coupled_kernel`): the work of
a step is vectorized across the cases, yet a case's result is the same bytes whatever else shares
its batch.  A batch costs less per step than a lone case, which costs no more than it would alone.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.analytic import checked_frequencies
from tugwar_ros.model.coefficients import MotorCoefficients
from tugwar_ros.validation import Range

TWO_PI = 2.0 * np.pi
SOLVER_SETTING = Range(0.0, low_open=True)  # tolerance, step
SOLVER_COUNT = Range(1, integer=True)  # min_cycles, max_steps
# first-window sizing, in slip cycles, relaxation times (e-folds) and beat periods; warm-up
# before the first window as a fraction of it
SLIP_CYCLES, RELAX, BEAT_CYCLES, WARM = 8, 25.0, 1.0, 0.25
# beats k . nu with |k|_1 up to this order are considered (two-helix ones up to PAIR_ORDER); a
# combination is a beat once it exceeds this many times its own uncertainty
COMBINATION_ORDER, PAIR_ORDER, BEAT_CLEARANCE = 4, 12, 3.0
# a beat is resolved only if it could move U_hat by more than this fraction of the tolerance
BEAT_SIGNIFICANCE = 0.1
# cases judged at a time (bounds the (cases, combinations) arrays); the widest motor the coupled
# model takes (the combinations grow like helices^4)
VERDICT_BLOCK, MAX_HELICES = 256, 6
# the longest step: times the stiffness (inside Dormand-Prince 5's stability interval on the
# negative real axis, about 3.3), and as the phase advance at the fastest rate a case's phases
# reach, rad (the embedded estimate's asymptotic regime: at 2.5 it fell short on the family)
MAX_STIFF_STEP, MAX_ADVANCE = 3.0, 1.5
# a lock must stand this many times the step's bias clear of its step-out (see _Batch.locks)
STEP_SHIFT = 4.0


@dataclass(frozen=True)
class CoupledResult:
    """Mean velocities of the coupled model, shape (motors, frequencies).

    Attributes:
        velocity: <U_hat>.
        error: estimated absolute error of ``velocity``: sum_j |A_j| (the larger distance of the
            weighted average of helix j's lag rate over the final window from its averages over
            either half + the step's bias, from the embedded fourth-order solution); inf where the
            final window was not trusted.
        converged: False where the next window or the slowest beat did not fit in ``max_steps``.
        rotation_rates: <dTheta_i/dtau>, shape (motors, frequencies, helices); padded slots 0.
        steps: integration steps spent per case (six evaluations of Eq 18 each).
    """

    velocity: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    rotation_rates: np.ndarray
    steps: np.ndarray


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
    row_sums = np.abs(np.where(coefficients.mask, _last_axis_sum(coefficients.coupling), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):  # padded slots: 0 / 0, masked out
        limits = np.where(coefficients.mask, coefficients.torque / row_sums, np.inf)
    return limits.min(axis=1)


def bump(s: np.ndarray) -> np.ndarray:
    """exp(-1 / (s (1 - s))) inside (0, 1), zero outside: the Birkhoff averaging weight.

    Where s (1 - s) < 1e-3 the weight is below exp(-1000), zero in double precision anyway.
    """
    return np.exp(-1.0 / np.maximum(s * (1.0 - s), 1e-3))


def _last_axis_sum(values: np.ndarray) -> np.ndarray:
    """Sum over the last axis, added slot by slot in order, so that padded zero slots change
    nothing (numpy's pairwise sum regroups the terms from 8 on)."""
    total = values[..., 0].copy()
    for column in range(1, values.shape[-1]):
        total += values[..., column]
    return total


def _row_dot(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """sum_n left[b, n] right[b, n], added column by column: each row's sum is the same whatever
    else shares the batch (einsum and matmul may pick a summation order by array shape)."""
    return _last_axis_sum(left * right)


def _combine(values: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """values @ vectors.T, (B, N) x (K, N) -> (B, K), added column by column (see ``_row_dot``)."""
    total = values[:, :1] * vectors[:, 0]
    for column in range(1, values.shape[1]):
        total += values[:, column:column + 1] * vectors[:, column]
    return total


@functools.lru_cache(maxsize=32)  # one per width (at most MAX_HELICES) in use; ms each to build
def combination_vectors(width: int, order: int = COMBINATION_ORDER, pair_order: int = PAIR_ORDER) -> np.ndarray:
    """Integer vectors k over ``width`` helices with at least two non-zero entries and first
    non-zero entry positive, shape (K, width): the beats k . nu between slip rates nu that an
    average must resolve.  Every k with |k|_1 <= ``order`` (p:q between two helices, p:q:r
    between three, ...), and the two-helix ones up to |k|_1 <= ``pair_order``: a helix just above
    its critical frequency slips with harmonics that hardly fall off (r near 1), so a p:q as far
    out as 1:6 can beat slowly and move the rates (seen on the random family: 5x the estimate).

    Built support by support (K grows like width^order / order!, not (2 order + 1)^width), once
    per width in a process, and returned read-only."""
    vectors = []
    for size in range(2, min(max(order, pair_order), width) + 1):
        most = pair_order if size == 2 else order
        if size > most:
            continue
        values = [v for v in itertools.product(range(-most, most + 1), repeat=size)
                  if v[0] > 0 and all(v) and sum(map(abs, v)) <= most]
        for support in itertools.combinations(range(width), size):
            for value in values:
                vector = np.zeros(width)
                vector[list(support)] = value
                vectors.append(vector)
    vectors = np.array(vectors).reshape(-1, width)
    vectors.setflags(write=False)
    return vectors


def _slowest_beat(full, uncertainty, moving, own_gain, frequency, propulsion, coupling, combinations, tolerance):
    """The slowest beat k . nu each case must resolve, (B,), inf where none, and whether a
    combination is still in doubt, (B,).

    Slipping helices beat at every combination k . nu of their mean lag rates with small integers
    (near p:q the slow beat is p nu_i - q nu_k, not nu_i - nu_k); the average has converged only
    over several periods of the slowest.  A combination counts as a beat once it stands clear of
    its own uncertainty; one that stays within rounding of zero is a mutual lock (a weak helix
    dragged along by a strong one, a p:q lock) and does not beat.

    How much a beat can move the rates: a helix slipping at nu under the gain g (Adler,
    dphi/dtau = f - g sin(phi)) turns with harmonics falling off as r^n, r = g / (f + nu); helices
    act on each other only through the off-diagonal G_ik, and the beat k . nu comes from the
    harmonics |k_i| of each.  One of them takes part through sin(phi_k) in G_ik sin(phi_k), whose
    harmonic n is of order r_k^(n - 1): near 1:1 two fast-slipping helices pull on each other's
    rates at first order, by about |G_ik| r_i (second-order averaging of Eq 18).  So the beat can
    move the rates by about max |G_ik| prod_i r_i^|k_i| / min_i r_i (i, k slipping).  Only beats
    that could move U_hat by more than BEAT_SIGNIFICANCE times the tolerance must be resolved (at
    high f, r is small and high orders vanish; weak helices barely act on each other).
    """
    support = np.abs(combinations)
    # a combination over a helix that does not slip duplicates a smaller one: skip it (0/1 sums, exact)
    valid = _combine((~moving).astype(float), (support > 0).astype(float)) == 0
    with np.errstate(invalid="ignore"):
        beat = np.abs(_combine(np.where(moving, full, 0.0), combinations))
        spread = _combine(np.where(moving, uncertainty, 0.0), support)
    scale = np.abs(np.where(moving, full, 0.0)).max(axis=1)[:, None]
    ratio = np.where(moving, own_gain / (frequency[:, None] + np.abs(full)), 1.0)
    log_ratio = np.log(np.clip(ratio, 1e-300, 1.0))
    # one helix of the combination takes part through sin(phi) itself, whose harmonic n falls off
    # as r^(n-1), not r^n: spare the support's smallest r one power (a conservative choice)
    smallest = np.zeros((full.shape[0], support.shape[0]))  # (B, K), helix by helix: no (B, K, N) array
    for helix in range(support.shape[1]):
        smallest = np.minimum(smallest, np.where(support[:, helix] > 0, log_ratio[:, helix:helix + 1], 0.0))
    log_reach = _combine(log_ratio, support) - smallest
    reach = _row_dot(np.abs(propulsion), np.ones_like(full)) * coupling
    with np.errstate(divide="ignore"):
        significant = np.log(np.maximum(reach, 1e-300))[:, None] + log_reach > np.log(BEAT_SIGNIFICANCE * tolerance)
    candidate = valid & significant & (beat > 1e-8 * scale)  # not a lock to rounding
    resolved = candidate & (beat > BEAT_CLEARANCE * spread)
    # a combination within its uncertainty of zero but not at rounding is a lock still settling,
    # or a beat slower than the window can yet tell (at a locking band's edge the beat phase
    # crawls through the ghost of the lock): neither is known until a longer window says which
    doubtful = (candidate & ~resolved).any(axis=1)
    return np.where(resolved, beat, np.inf).min(axis=1, initial=np.inf), doubtful


class _Batch:
    """Integration state and window sums of the cases still running; compacted as cases finish.

    Every quantity is per case (row): a case's arithmetic never mixes with another's, so its
    result does not depend on which cases share the batch.
    """

    def __init__(self, gain, correction, propulsion, response, mask, frequency, stiffness, dt, window, lock_threshold,
                 index):
        count, width = propulsion.shape
        self.response = response
        self.stiffness = stiffness
        self.gain, self.correction = gain, correction
        self.propulsion, self.mask, self.frequency = propulsion, mask, frequency
        self.dt, self.window, self.lock_threshold, self.index = dt, window, lock_threshold, index
        self.drive = np.where(mask, frequency[:, None], 0.0)  # padded slots stay still
        self.helices = mask.sum(axis=1)  # real helices come first, padded slots after
        self.own_gain = np.where(mask, gain - correction * propulsion * gain, 1.0)  # G_jj
        # sum_k |G_jk| over k != j: how hard the other helices can drive helix j
        self.cross_drive = np.where(mask, _last_axis_sum(np.abs(response)) - np.abs(self.own_gain), 0.0)
        self.time = np.zeros(count)
        self.phase = np.zeros((count, width))  # every helix starts aligned with the field
        self.rate = self.drive.copy()  # dphi/dtau at phi = 0
        self.turns = np.zeros((count, width))  # whole turns of the lag phases: the slips
        self.window_level = np.zeros((count, width))  # the turns at the window's start
        self.steps = np.zeros(count, dtype=np.int64)
        self.window_start = np.zeros(count)
        self.sums = np.zeros((count, 3, width))  # weighted increments: whole window, first, second half
        self.weights = np.zeros((count, 3))
        # the bump-weighted local errors of the embedded fourth-order solution: the step's bias
        self.error_sum = np.zeros((count, width))
        self.peak_rate = np.zeros(count)  # the fastest lag rate seen in the window (kernel)

    def restart(self, which, window, dt):
        """Start a new window of length ``window`` with step ``dt`` for the cases in ``which``."""
        self.window = np.where(which, window, self.window)
        self.window_start = np.where(which, self.time, self.window_start)
        self.window_level = np.where(which[:, None], self.turns, self.window_level)
        self.dt = np.where(which, dt, self.dt)
        self.sums[which] = 0
        self.weights[which] = 0
        self.error_sum[which] = 0
        self.peak_rate[which] = 0

    def keep(self, which):
        for name, value in list(vars(self).items()):
            if isinstance(value, np.ndarray) and value.shape[:1] == which.shape:
                setattr(self, name, np.ascontiguousarray(value[which]))

    def advance(self, max_steps: int):
        """Every case to the end of its window (see :func:`coupled_kernel.advance`)."""
        # imported here: the kernel (built ahead, else numba's JIT) costs its loading only to processes
        # that average the coupled model
        from tugwar_ros.model.kernel_ahead import kernel

        advance, first_use = kernel()
        with first_use():  # the JIT's cold cache compiles: said on stderr, and Ctrl-C kept
            advance(self.gain, self.correction, self.propulsion, self.drive, self.helices, self.dt,
                    self.window_start, self.window, self.time, self.phase, self.turns, self.rate, self.sums,
                    self.weights, self.error_sum, self.peak_rate, self.steps, max_steps)

    def locks(self, full, crossings, bias):
        """Which helices that did not slip in the window are locked (or harmless), which cases
        must refine their step before that can be told, and how far the harmless ones could still
        move U_hat, (B, N), (B,) and (B,).

        A helix that did not slip is either locked or crawling through a slip bottleneck.  In
        the Adler picture dphi/dtau = f - f_c sin(phi), a bottleneck approached with stiffness
        kappa = f_c cos(phi) > 0 has dphi/dtau >= kappa^2 / (2 f_c), while a locked helix only
        relaxes towards zero mean rate: it is locked when its mean rate is far below that bound
        and too small to bias U_hat.  Two things can fool that bound, and each is ruled out:

        - the other helices drive this one by up to sum_k |G_jk| (k != j), which moves its
          effective step-out by as much: just past that step-out a helix crawls through the
          ghost of its lock, with a stiffness at its present phase that the bound calls a lock,
          for longer than a window (the passage takes ~ 1/sqrt(F - F_step-out)).  The bound
          decides only a lock stiffer than that drive can undo (kappa^2 > 2 G_jj sum_k |G_jk|);
        - the step: the discrete solution sees each helix's drive off by up to its bias, so a
          lock within STEP_SHIFT |bias| of its step-out (kappa^2 / (2 G_jj), the Adler margin)
          may be the step's, not Eq (18)'s.

        The rest must pass the sound test, which needs no stiffness: at or near a step-out a
        helix whose lag rate stays below delta in a bottleneck has a mean lag rate of at most
        sqrt(2 f_c delta) (Adler), so whether it slips or not cannot move U_hat by more than
        |A_j| sqrt(2 f_c delta); delta is at most the measured mean rate plus the step's shift.
        A case that would pass but for the step's shift refines its step.
        """
        calm = crossings == 0
        stiffness = self.own_gain * np.cos(self.phase)
        margin = stiffness**2 / (2.0 * self.own_gain)  # the Adler distance from the step-out
        shift = STEP_SHIFT * np.abs(bias)
        small = np.abs(self.propulsion * full) <= self.lock_threshold
        adler = calm & (stiffness > 0) & (np.abs(full) <= 0.01 * margin) & small \
            & (stiffness**2 > 2.0 * self.own_gain * self.cross_drive)

        def reach(delta):  # how far U_hat could move if the helix slips after all (Adler)
            return np.abs(self.propulsion) * np.sqrt(2.0 * self.own_gain * delta)

        stiff_lock = adler & (margin > shift)
        harmless = calm & (reach(np.abs(full) + shift) <= self.lock_threshold)
        locked = stiff_lock | harmless
        refine = np.any(self.mask & ~locked & (adler | (calm & (reach(np.abs(full)) <= self.lock_threshold))), axis=1)
        # what a helix accepted only as harmless could still do to U_hat belongs in the estimate
        slack = np.where(self.mask & harmless & ~stiff_lock, reach(np.abs(full) + shift), 0.0)
        return locked, refine, _last_axis_sum(slack)

    def verdict(self, min_cycles: int, combinations: np.ndarray, tolerance: float):
        """Lag-rate estimates and their uncertainty, whether the window may be trusted, and the
        window the slowest resolved beat asks for."""
        with np.errstate(invalid="ignore", divide="ignore"):
            full, first, second = (self.sums / (self.weights * self.dt[:, None])[:, :, None]).transpose(1, 0, 2)
        # The whole-window average converges faster than either half (Birkhoff weighting), so its
        # distance from a half is about that half's error: a bound on the whole window's.  Not the
        # halves' difference: on a periodic orbit a window of 2n slip periods has halves exactly n
        # periods apart, with the same error, and their difference says nothing.
        uncertainty = np.maximum(np.abs(full - first), np.abs(full - second))
        crossings = np.abs(self.turns - self.window_level)  # the slips in the window
        slipped = crossings >= min_cycles
        # The step's bias of a mean rate: local errors accumulate along the phases (across them
        # they relax), so the weighted mean of the embedded fourth-order solution's local errors
        # per unit time is its drift from the fifth-order one, an estimate (from above, in the
        # asymptotic regime) of the fifth-order run's bias
        with np.errstate(invalid="ignore", divide="ignore"):
            bias = self.error_sum / (self.weights[:, 0] * self.dt)[:, None]
        locked, refine, slack = self.locks(full, crossings, bias)
        trusted = np.all(~self.mask | slipped | locked, axis=1)
        # the beats between the helices that slip (see _slowest_beat)
        moving = self.mask & ~locked
        pairs = moving[:, :, None] & moving[:, None, :] & ~np.eye(moving.shape[1], dtype=bool)
        coupling = np.where(pairs, np.abs(self.response), 0.0).max(axis=(1, 2), initial=0.0)
        slowest_beat = np.full(full.shape[0], np.inf)
        doubtful = np.zeros(full.shape[0], dtype=bool)
        for block in range(0, full.shape[0], VERDICT_BLOCK):  # bounded memory: (block, K) at a time
            rows = slice(block, block + VERDICT_BLOCK)
            slowest_beat[rows], doubtful[rows] = _slowest_beat(
                full[rows], uncertainty[rows], moving[rows], self.own_gain[rows], self.frequency[rows],
                self.propulsion[rows], coupling[rows], combinations, tolerance)
        needed = BEAT_CYCLES * TWO_PI / slowest_beat
        trusted &= ~doubtful
        # A slipping helix's mean rate feels the step's shift of its drive amplified near its
        # step-out: it crawls through a bottleneck whose depth delta the shift moves, and its
        # rate nu = sqrt(2 G_jj delta) (Adler) moves by G_jj / nu times the shift
        with np.errstate(divide="ignore", invalid="ignore"):
            amplification = np.where(moving, np.maximum(1.0, self.own_gain / np.abs(full)), 1.0)
        bias = bias * np.where(np.isfinite(amplification), amplification, 1.0)
        return full, uncertainty, bias, trusted, needed, refine, slack


def check_coupled_input(coefficients: MotorCoefficients, *, tolerance: float = 2e-4, step: float = 1.5,
                        min_cycles: int = 4, max_steps: int = 200_000) -> None:
    """What :func:`coupled_velocity` refuses before it integrates anything (one line each), so that a
    cluster can check a sweep before it starts: too many helices, and solver settings out of range."""
    width = coefficients.propulsion.shape[1]
    if width > MAX_HELICES:
        raise TugwarInputError(f"coupled model: a motor has {width} helices; allowed: at most {MAX_HELICES} "
                               "(or --model decoupled)")
    if not np.array_equal(coefficients.mask, np.arange(width) < coefficients.mask.sum(axis=1, keepdims=True)):
        raise ValueError("coefficients.mask must list each motor's helices first and its padded slots after")
    for name, value in (("tolerance", tolerance), ("step", step)):
        SOLVER_SETTING.check(value, "coupled model", name)
    for name, value in (("min_cycles", min_cycles), ("max_steps", max_steps)):
        SOLVER_COUNT.check(value, "coupled model", name)


def _first_window(magnitude, mask, critical, stiffness, dt, max_steps):
    """Each case's first window, from the decoupled picture (Adler): a helix above its critical
    frequency slips at the lag rate nu = sqrt(f^2 - f_c^2), one below relaxes at sqrt(f_c^2 - f^2);
    two slipping helices beat at |nu_i - nu_k|.  The window covers enough of each of these time
    scales, and fits the budget at the a-priori step ``dt``."""
    above = mask & (magnitude[:, None] > critical)
    gap = np.sqrt(np.abs(magnitude[:, None] ** 2 - critical**2))
    gap = np.maximum(gap, 1e-3 * np.maximum(magnitude[:, None], critical))
    slip_time = np.where(above, SLIP_CYCLES * TWO_PI / gap, 0.0).max(axis=1)
    relax_time = np.where(mask & ~above, RELAX / gap, 0.0).max(axis=1)
    beat = np.abs(gap[:, :, None] - gap[:, None, :])
    beating = above[:, :, None] & above[:, None, :] & (beat > 1e-3 * magnitude[:, None, None])
    beat_time = BEAT_CYCLES * TWO_PI / np.where(beating, beat, np.inf).min(axis=(1, 2))
    window = np.clip(np.maximum.reduce([slip_time, relax_time, beat_time]), 8 * TWO_PI / magnitude, 2e3)
    return np.minimum(window, 0.9 * max_steps * dt / (1.0 + WARM)), above


def _started_batch(coefficients, motor_of, magnitude, index, tolerance, step, max_steps) -> _Batch:
    """The batch of cases that need integrating, warmed up and at the start of its first window."""
    response = coefficients.response[motor_of]
    mask = coefficients.mask[motor_of]
    row_sums = _last_axis_sum(np.abs(response))  # |G| by rows: what can drive each helix's phase
    stiffness = row_sums.max(axis=1)
    dt = np.minimum(step, MAX_ADVANCE) / (magnitude + stiffness)  # the a-priori bound on a phase's rate
    window, above = _first_window(magnitude, mask, coefficients.critical_frequencies[motor_of], stiffness, dt,
                                  max_steps)
    lock_threshold = tolerance / (2.0 * mask.sum(axis=1, keepdims=True))  # per helix, in U_hat
    batch = _Batch(coefficients.isolated_gain[motor_of], coefficients.correction[motor_of],
                   coefficients.propulsion[motor_of], response, mask, magnitude, stiffness, dt, WARM * window,
                   lock_threshold, index)
    # The warm-up lets the transient go, at the step of the a-priori rate bound; its sums are
    # dropped.  The first window's step then counts each helix the decoupled picture has slipping
    # at its a-priori bound (f + its row sum of |G|), the others at the fastest rate the warm-up
    # saw, so that a strong helix that is locked does not hold the step down as if it could slip.
    batch.advance(max_steps)
    slipping_bound = magnitude + np.where(above, row_sums, 0.0).max(axis=1)
    rate_estimate = np.maximum.reduce([batch.peak_rate, slipping_bound, magnitude])
    first_dt = np.minimum(np.minimum(step, MAX_ADVANCE) / rate_estimate, MAX_STIFF_STEP / stiffness)
    batch.restart(np.ones(index.size, dtype=bool), window, first_dt)
    return batch


def _next_window(batch, needed, trusted, step_error, refine, tolerance, max_steps):
    """The next window and step of every case (those that pass or run out are dropped after).

    The window: twice as long, or as long as the slowest beat asks if that fits the budget (a
    beat read off rates that are still converging, a weak helix still settling into a lock with a
    strong one, may vanish in a longer window: only doubling finds out).

    The step: the estimated bias goes as dt^4 (the embedded fourth-order solution's), so aim it at
    a quarter of the tolerance, within two limits: dt times the stiffness (Gershgorin's bound on
    the Jacobian of Eq 18) stays inside Dormand-Prince's stability interval, and no step advances a
    phase by more than MAX_ADVANCE rad at the fastest rate the window saw.  Halve a step whose bias
    alone took half the tolerance, and one that may make a lock of its own (``refine``)."""
    beat_fits = batch.steps + needed / batch.dt <= max_steps
    next_window = np.where(trusted & beat_fits, np.clip(needed, 2.0 * batch.window, 64.0 * batch.window),
                           2.0 * batch.window)
    with np.errstate(divide="ignore"):
        aim = np.clip((0.25 * tolerance / step_error) ** 0.25, 0.5, 4.0)
    limit = np.minimum(MAX_STIFF_STEP / batch.stiffness, MAX_ADVANCE / np.maximum(batch.peak_rate, batch.frequency))
    next_dt = np.where(trusted, np.minimum(aim * batch.dt, limit), batch.dt)
    next_dt = np.where(trusted & (step_error > 0.5 * tolerance), 0.5 * batch.dt, next_dt)
    next_dt = np.where(refine, np.minimum(next_dt, 0.5 * batch.dt), next_dt)
    return next_window, next_dt


def coupled_velocity(
    coefficients: MotorCoefficients,
    frequencies,
    *,
    tolerance: float = 2e-4,
    step: float = 1.5,
    min_cycles: int = 4,
    max_steps: int = 200_000,
) -> CoupledResult:
    """<U_hat> of the coupled model (Eqs 18, 23) for every motor at every frequency.

    Args:
        coefficients: the batch of motors (:func:`~tugwar_ros.model.coefficients.motor_coefficients`).
        frequencies: nondimensional frequencies f = omega_h / Omega, any sign, shape (F,).
        tolerance: target absolute error in U_hat per case.
        step: first step as the largest phase advance per step, rad (at most ``MAX_ADVANCE``);
            later windows aim their step at a bias of a quarter of the tolerance.
        min_cycles: slip cycles a slipping helix must complete in an accepted window.
        max_steps: integration steps per case (Dormand-Prince, six evaluations of Eq 18 each); a
            window that would not fit is not started, and the case is returned with ``converged``
            False.

    Returns:
        :class:`CoupledResult`.  U(-f) = -U(f) holds exactly: each |f| is integrated once.
    """
    frequencies = checked_frequencies(frequencies)
    check_coupled_input(coefficients, tolerance=tolerance, step=step, min_cycles=min_cycles, max_steps=max_steps)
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

    batch = _started_batch(coefficients, motor_of, magnitude, index, tolerance, step, max_steps)
    combinations = combination_vectors(width)
    while batch.index.size:
        batch.advance(max_steps)  # every case is at the end of its window now (or out of steps)
        full, uncertainty, bias, trusted, needed, refine, slack = batch.verdict(min_cycles, combinations, tolerance)
        velocity = _row_dot(batch.propulsion, batch.frequency[:, None] - full)
        # each helix's rate uncertainty counts in full: rates that err together (a mutual lock)
        # must not cancel in the estimate
        averaging_error = _row_dot(np.abs(batch.propulsion), uncertainty)
        step_error = _row_dot(np.abs(batch.propulsion), np.abs(bias))
        error = averaging_error + step_error + slack
        long_enough = batch.window >= needed
        passed = trusted & long_enough & (error <= tolerance)
        next_window, next_dt = _next_window(batch, needed, trusted, step_error, refine, tolerance, max_steps)
        fits = batch.steps + next_window / next_dt + 2.0 <= max_steps
        exhausted = ~passed & (~fits | (batch.steps >= max_steps))
        done = passed | exhausted
        if done.any():
            target = batch.index[done]
            flat["velocity"][target] = velocity[done]
            honest = trusted[done] & long_enough[done]
            flat["error"][target] = np.where(honest, error[done], np.inf)
            flat["steps"][target] = batch.steps[done]
            flat_converged[target] = passed[done]
            flat_rates[target] = np.where(batch.mask[done], batch.frequency[done, None] - full[done], 0.0)
        batch.restart(~done, next_window, next_dt)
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
