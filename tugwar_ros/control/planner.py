"""The selector's control policy, ROS-free: measured positions in, a frequency command out.

:class:`Planner` is fed, once per control slot, the measured positions of every motor along the
rotation axis (m), their stamp (s) and the field amplitude (T); :meth:`Planner.step` returns the
frequency command (Hz, signed), the mode, the selected motors and the log lines.  Two strategies
on the same tables, the same learning and the same completion rule:

- ``sequential``: one motor at a time in its band (the frequency that moves it toward its goal
  most selectively, speed capped at |error| / ``approach_time``), rest, settle, correct, next
  motor; passes over the fleet for motors the others displaced.
- ``simultaneous``: every motor at once, the minimum-time dwell times of :mod:`.lp` re-planned
  from the measured positions every slot (receding horizon), then rest and check; corrections
  re-plan the same way.

``done`` means every motor within ``goal_tolerance`` by the measured positions (averaged over the
last half of the settling rest); otherwise the planner ends in ``failed`` with the motors and the
reason.  The velocity table is the design's (decoupled Eq 31 or coupled Eq 18, SI through Eq 15)
corrected by what :class:`~.learning.FleetLearner` learned from every motor's observed motion.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from tugwar_ros.control.calibration import Measurements
from tugwar_ros.control.learning import SCALES, FleetLearner
from tugwar_ros.control.lp import MAX_COLUMNS, Plan, dwell_times, independence_problems, offered_columns
from tugwar_ros.control.tables import (
    DEFAULT_FREQUENCY_RESOLUTION,
    DEFAULT_MAX_FREQUENCY,
    DEFAULT_MIN_SELECTIVITY,
    Decision,
    VelocityTable,
    candidate_mask,
    check_table_size,
    choose_frequency,
    operating_band,
    rest_frequency,
    robust_table,
    run_around,
    selectivity_text,
    velocity_table,
    with_velocity,
)
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model import Motor, motor_coefficients
from tugwar_ros.validation import is_real

SETTLE_EXTENSIONS = 4  # a settling motor is judged after at most this many settle_time
LEARN_TRANSIENT = 0.3  # s after a frequency change before a segment is measured (re-locking, latency)
# a long dwell is cut into segments of this length (s), and the fleet is re-fitted at this interval
# (s): 1 s / 0.5 s (was 2 s / 1 s) corrects a column that moves the motors otherwise than predicted
# within ~1.8 s of entering it instead of ~3.3 s (bench_control at 8 motors: 90 -> 95-100 % success)
SEGMENT_LENGTH = 1.0
FIT_INTERVAL = 0.5
AMPLITUDE_TOLERANCE = 0.01  # a table serves field amplitudes within this fraction of its own


def learner_form(model: str) -> str:
    """The form the learner fits for a table ``model``: the mean-field closure for a mean-field table,
    else the decoupled Eq (31) (the coupled model has no closed form to fit; its table's difference
    from Eq (31) is taken out of the observations)."""
    return "mean-field" if model == "mean-field" else "decoupled"


class Mode(Enum):
    WAITING = "waiting"
    IDENTIFYING = "identifying"
    MOVING = "moving"
    SETTLING = "settling"
    DONE = "done"
    FAILED = "failed"


ENDED = (Mode.DONE, Mode.FAILED)


class Strategy(Enum):
    SEQUENTIAL = "sequential"
    SIMULTANEOUS = "simultaneous"


STRATEGIES = tuple(strategy.value for strategy in Strategy)
DEFAULT_STRATEGY = "simultaneous"  # the benchmark's better one (docs/control.md)


# the numeric settings' allowed ranges, inclusive (the selector node's parameter ranges are these)
LIMITS = {
    "max_frequency": (0.1, 1000.0),
    "frequency_resolution": (1e-4, 10.0),
    "goal_tolerance": (1e-9, 1.0),
    "stop_fraction": (0.05, 1.0),
    "fleet_stop_fraction": (0.05, 1.0),
    "final_approach": (0.0, 1.0),
    "final_band": (0.0, 1e-3),
    "max_corrections": (0, 100),
    "control_rate": (0.1, 1000.0),
    "approach_time": (0.01, 1e4),
    "min_speed": (0.0, 1.0),
    "selectivity_target": (1.0, 1e9),
    "min_selectivity": (1.0, 1e9),
    "rest_frequency": (-1.0, 1000.0),
    "settle_time": (0.0, 60.0),
    "robustness": (0.0, 0.5),
    "progress_window": (0.05, 600.0),
    "progress_fraction": (0.0, 1.0),
    "max_passes": (1, 100),
    "identify_dwell": (0.1, 60.0),
    "identify_points": (0, MAX_COLUMNS // 2),
    "position_noise": (1e-9, 1e-3),
    "time_limit": (1.0, 1e6),
}


INTEGER_SETTINGS = ("max_corrections", "max_passes", "identify_points")  # counts: whole numbers only


@dataclass(frozen=True)
class Settings:
    """The planner's parameters (the selector node's, same names; SI units)."""

    strategy: str = DEFAULT_STRATEGY
    model: str = "decoupled"
    max_frequency: float = DEFAULT_MAX_FREQUENCY  # Hz
    frequency_resolution: float = DEFAULT_FREQUENCY_RESOLUTION  # Hz
    goal_tolerance: float = 2.0e-6  # m
    stop_fraction: float = 0.25
    fleet_stop_fraction: float = 0.75
    final_approach: float = 6.0e-6  # m: simultaneous, the final approach once every motor is within this
    final_band: float = 0.5e-6  # m: ... where a motor within this of its goal only has to stay within it
    max_corrections: int = 8
    control_rate: float = 20.0  # Hz
    approach_time: float = 2.0  # s
    min_speed: float = 2.0e-7  # m/s
    selectivity_target: float = 50.0
    min_selectivity: float = DEFAULT_MIN_SELECTIVITY
    rest_frequency: float = -1.0  # Hz, < 0: automatic
    settle_time: float = 0.5  # s
    robustness: float = 0.05
    progress_window: float = 1.5  # s
    progress_fraction: float = 0.25
    max_passes: int = 3
    autostart: bool = True
    learn: bool = True
    identify: bool = False
    identify_dwell: float = 1.0  # s per frequency and sense of the identification sweep
    identify_points: int = 0  # sweep frequencies: 0 = each motor's fastest; N = N spread over the LP's columns
    position_noise: float = 0.5e-6  # m, expected error of one measured displacement
    time_limit: float = 1200.0  # s of control after which the planner gives up

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise TugwarInputError(f"strategy = {self.strategy!r}; allowed: {', '.join(STRATEGIES)}")
        for name, (low, high) in LIMITS.items():
            value = getattr(self, name)
            if not is_real(value) or not low <= value <= high:  # NaN too
                raise TugwarInputError(f"{name} = {value!r} is out of range; allowed: {low:g} .. {high:g}")
            if name in INTEGER_SETTINGS and value != int(value):
                raise TugwarInputError(f"{name} = {value!r} is not a whole number; allowed: {low:g} .. {high:g}, whole")
        if self.rest_frequency > self.max_frequency:
            raise TugwarInputError(f"rest_frequency = {self.rest_frequency:g} Hz is above max_frequency "
                                   f"{self.max_frequency:g} Hz; allowed: < 0 (automatic) or 0 .. max_frequency")

    @classmethod
    def from_mapping(cls, values: Mapping) -> Settings:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{key: value for key, value in values.items() if key in names})


@dataclass(frozen=True)
class FleetModel:
    """What the planner knows of the fleet: names, designs and the lab's scales (no lab file)."""

    names: tuple[str, ...]
    motors: tuple[Motor, ...]
    length_scale: float  # R, m
    omega_per_tesla: float  # Omega_B / B, rad/(s T) (Eq 15)


@dataclass
class Step:
    """What one control slot decided."""

    frequency: float  # Hz
    mode: Mode
    selected: tuple[int, ...]
    log: list = field(default_factory=list)  # (level, text): level "info", "warning" or "error"
    decision: Decision | None = None


class Planner:
    """The fleet's control policy; :meth:`step` once per control slot on the measured positions."""

    def __init__(self, fleet: FleetModel, goals: np.ndarray, settings: Settings = Settings()):
        self.fleet = fleet
        self.names = list(fleet.names)
        self.coefficients = motor_coefficients(list(fleet.motors))
        self.goals = np.asarray(goals, dtype=float).copy()  # (M,) along the axis, m
        self.learner = None
        self.model_table = None
        self.measurements = Measurements(len(self.names))  # every segment observed (a calibration's content)
        self.set_settings(settings)
        self.restart()

    # configuration -------------------------------------------------------------------------
    def set_settings(self, settings: Settings) -> None:
        check_table_size(settings.max_frequency, settings.frequency_resolution, len(self.names))
        previous = getattr(self, "settings", None)
        self.settings = settings
        self.strategy = Strategy(settings.strategy)
        form = learner_form(settings.model)
        if self.learner is None or self.learner.form != form:  # a new form learns from what was measured
            self.new_learner(form)
        self.learner.position_noise = settings.position_noise
        if previous is None or any(getattr(previous, key) != getattr(settings, key) for key in
                                   ("model", "max_frequency", "frequency_resolution", "robustness")):
            self.model_table = None

    def load_measurements(self, measurements: Measurements) -> None:
        """Start from ``measurements`` of this fleet (a calibration file's): the learner is fed them
        at the next table (``ensure_table``), and a sweep among them (``identified``) is not run again."""
        if measurements.motor_count != len(self.names):
            raise TugwarInputError(f"measurements of {measurements.motor_count} motors; the fleet has "
                                   f"{len(self.names)}")
        self.measurements = measurements.copy()
        self.new_learner(self.learner.form)

    def new_learner(self, form: str) -> None:
        """A learner of ``form`` with nothing fitted yet; the next table (``ensure_table``) feeds it
        every measured segment (``feed_learner``)."""
        self.learner = FleetLearner(self.coefficients, self.fleet.length_scale, form=form,
                                    position_noise=self.settings.position_noise)
        self.learner_fed = self.measurements.count == 0
        self.model_table = None

    @property
    def identified(self) -> bool:
        """The identification sweep ran to its end for this fleet (``identify``: once per fleet)."""
        return self.measurements.identified

    def set_goals(self, goals: np.ndarray) -> None:
        self.goals = np.asarray(goals, dtype=float).copy()
        self.restart()

    def restart(self) -> None:
        self.mode = Mode.WAITING
        self.now = None
        self.selected = 0
        self.passes = 1
        self.reached = np.zeros(len(self.names), dtype=bool)
        self.reached_time = np.full(len(self.names), math.nan)
        self.unplaceable: dict[int, str] = {}
        self.corrections = 0
        self.mode_since = None
        self.started = None
        self.decision = None
        self.command = 0.0
        self.column = None  # simultaneous: the table column being executed
        self.region = None
        self.region_sign = 0.0
        self.region_motor = None
        self.progress_start = None
        self.failure = None  # (reason, motor rows)
        self.settle_samples = []
        self.sweep = []
        self.segment = None
        self.last_fit = None
        self.plan_warned = False
        self.edge_warned = np.zeros(len(self.names), dtype=bool)
        if self.model_table is not None:
            self.blocked = np.zeros(self.table.velocity.shape, dtype=bool)

    # tables ------------------------------------------------------------------------------------
    def ensure_table(self, amplitude: float, log: list) -> None:
        table = self.model_table
        if table is not None and abs(amplitude - table.amplitude) <= AMPLITUDE_TOLERANCE * table.amplitude:
            return
        c = self.settings
        self.omega = self.fleet.omega_per_tesla * amplitude
        self.model_table = self.design_table(amplitude)
        self.nondimensional = 2 * math.pi * self.model_table.frequencies / self.omega
        # the learner fits deviations of the design in its form (learner_form); with a table of another
        # model (coupled) the table's own difference from that form is taken out of what it observes
        # (else the coupling would be counted twice: once in the table, once in the fit)
        self.coupling = None
        if c.model != self.learner.form:
            decoupled = velocity_table(self.fleet.motors, self.omega, self.fleet.length_scale, amplitude,
                                       c.max_frequency, c.frequency_resolution, "decoupled")
            self.coupling = self.model_table.velocity - decoupled.velocity
        self.learner.clear_columns()  # filed under the old grid
        if not self.learner_fed:
            self.feed_learner(log)
        self.rebuild_learned()
        self.blocked = np.zeros(self.table.velocity.shape, dtype=bool)
        self.region = None
        self.rest = rest_frequency(self.table) if c.rest_frequency < 0 else c.rest_frequency
        self.rest_index = int(np.argmin(np.abs(self.table.frequencies - self.rest)))
        self.columns = offered_columns(self.table.frequencies, self.table.velocity)
        bands = []
        for row, name in enumerate(self.names):
            low, high, best = operating_band(self.table, row, c.min_selectivity)
            bands.append(f"{name} {low:.2f}-{high:.2f} Hz (best selectivity {selectivity_text(best)})"
                         if math.isfinite(low) else f"{name} none (selectivity >= {c.min_selectivity:g} nowhere)")
        log.append(("info", f"{c.model} velocity tables at {amplitude * 1e3:g} mT, robust to +-{c.robustness:g} x F; "
                            f"bands: " + "; ".join(bands) + f"; rest at {self.rest:g} Hz; strategy {c.strategy}"))
        log.extend(("warning", line) for line in self.diagnose())

    def design_table(self, amplitude: float) -> VelocityTable:
        """The model the planner starts from (before learning): the designs' velocity table at
        ``amplitude`` T (Omega_B = ``self.omega``).  A diagnostic may override it, e.g. with the
        realized fleet's table, to measure what perfect knowledge would give."""
        c = self.settings
        return velocity_table(self.fleet.motors, self.omega, self.fleet.length_scale, amplitude,
                              c.max_frequency, c.frequency_resolution, c.model)

    def rebuild_learned(self) -> None:
        velocity = self.model_table.velocity
        if self.settings.learn and self.learner.count:
            velocity = velocity + self.learner.velocity_change(self.nondimensional, self.omega)
            window = max(self.settings.robustness, 0.01)
            velocity = self.learner.corrected(velocity, self.model_table.frequencies, window)
        self.learned_table = with_velocity(self.model_table, velocity)
        self.table = robust_table(self.learned_table, self.settings.robustness)
        self.basis = None  # the LP's optimal basis is optimal only for this table

    def diagnose(self) -> list[str]:
        """At start: motors that cannot be placed independently, bands the robustness window erases."""
        c = self.settings
        lines = [f"cannot place independently: {problem}"
                 for problem in independence_problems(self.table.velocity, self.names, c.min_speed)]
        # a slipping helix re-locks when a move stops: the motor settles up to R |A_j| pi away (Eq 23)
        kick = self.fleet.length_scale * math.pi * np.abs(self.coefficients.propulsion).max(axis=1)
        room = c.goal_tolerance
        for row in np.flatnonzero(kick > room):
            lines.append(f"'{self.names[row]}' can be kicked up to {kick[row] * 1e6:.2f} um (R |A_j| pi) when a move "
                         f"stops, more than goal_tolerance {room * 1e6:g} um: expect corrections, maybe no placement")
        resting = np.abs(self.learned_table.velocity[:, self.rest_index])
        if c.rest_frequency >= 0 and resting.max() > c.min_speed:
            lines.append(f"rest_frequency {c.rest_frequency:g} Hz moves " + ", ".join(
                f"'{self.names[r]}' ({resting[r] * 1e6:.3g} um/s)" for r in np.flatnonzero(resting > c.min_speed))
                + ": they drift while the fleet rests (< 0 picks a frequency below every band)")
        for row, name in enumerate(self.names):
            low, high, _ = operating_band(self.learned_table, row, c.min_selectivity)
            if not math.isfinite(low):
                if self.strategy is Strategy.SEQUENTIAL:
                    lines.append(f"'{name}' has no operating band (selectivity >= {c.min_selectivity:g}) below "
                                 f"{c.max_frequency:g} Hz: the sequential strategy cannot move it alone")
                continue
            robust_low, _, _ = operating_band(self.table, row, c.min_selectivity)
            if high - low < c.robustness * (low + high) or not math.isfinite(robust_low):
                lines.append(f"'{name}' band {low:.2f}-{high:.2f} Hz is narrower than the robustness window "
                             f"(+-{c.robustness:g} x F): " + ("the robust table has no band for it"
                                                             if not math.isfinite(robust_low) else "barely usable"))
        return lines

    # the control step --------------------------------------------------------------------------
    def step(self, positions: np.ndarray, stamp: float, amplitude: float | None) -> Step:
        """One control slot on ``positions`` (M,) m along the axis, measured at ``stamp`` s."""
        log = []
        self.now = float(stamp)
        self.positions = np.asarray(positions, dtype=float)
        if amplitude is None:
            if self.model_table is None:
                return Step(0.0, self.mode, (), log)
            amplitude = self.model_table.amplitude
        self.ensure_table(amplitude, log)
        if self.mode not in ENDED:  # a run that ended learns nothing more until new goals or a restart
            self.observe(log)
        c = self.settings
        error = self.goals - self.positions
        if self.mode is Mode.WAITING:
            if not c.autostart:
                return self.output(self.rest, log)
            self.started = self.now
            if c.identify and not self.identified:  # once per fleet: new goals and restarts reuse what was learned
                self.sweep = self.identification_sweep()
                frequencies = [float(self.table.frequencies[k]) for k, _ in self.sweep[::2]]
                where = (", ".join(f"{f:+.2f}" for f in frequencies) if len(frequencies) <= 12 else
                         f"{len(frequencies)} frequencies from {frequencies[0]:+.2f} to {frequencies[-1]:+.2f}")
                log.append(("info", f"identification sweep: {len(self.sweep)} dwells of {c.identify_dwell:g} s at "
                                    f"{where} Hz and back ({len(self.sweep) * c.identify_dwell:g} s)"))
                self.set_mode(Mode.IDENTIFYING)
            else:
                self.begin(error, log)
        if self.mode is Mode.IDENTIFYING:
            while self.sweep and self.now >= self.sweep[0][1]:
                self.sweep.pop(0)
            if self.sweep:
                return self.output(float(self.table.frequencies[self.sweep[0][0]]), log)
            self.measurements.identified = True  # a sweep cut short by a restart runs again
            self.fit(log, force=True)
            self.begin(error, log)
        if self.mode in ENDED:
            return self.output(self.rest, log)
        if self.now - self.started > c.time_limit:
            out = tuple(int(r) for r in np.flatnonzero(np.abs(error) > c.goal_tolerance))
            self.fail(f"time_limit {c.time_limit:g} s reached", out or tuple(range(len(self.names))), log)
            return self.output(self.rest, log)
        if self.strategy is Strategy.SEQUENTIAL:
            return self.step_sequential(error, log)
        return self.step_simultaneous(error, log)

    def begin(self, error: np.ndarray, log: list) -> None:
        if np.all(np.abs(error) <= self.settings.goal_tolerance):
            log.append(("info", "every motor is at its goal already"))
            self.start_settling()
            return
        if self.strategy is Strategy.SEQUENTIAL:
            self.selected = self.next_motor(error, start=0)
        self.set_mode(Mode.MOVING)

    def output(self, frequency: float, log: list, decision: Decision | None = None) -> Step:
        self.command = float(frequency)
        if self.mode is Mode.MOVING and self.strategy is Strategy.SIMULTANEOUS:
            selected = tuple(range(len(self.names)))
        elif self.mode in (Mode.MOVING, Mode.SETTLING) and self.strategy is Strategy.SEQUENTIAL:
            selected = (self.selected,)
        elif self.mode is Mode.FAILED:
            selected = self.failure[1]
        else:
            selected = ()
        if self.mode in ENDED:
            self.segment = None  # the rests after done or failed are not measured: they would crowd out
        else:                    # the informative segments (the learner's window, a calibration file)
            self.track_segment()
        return Step(self.command, self.mode, selected, log, decision)

    def set_mode(self, mode: Mode) -> None:
        self.mode = mode
        self.mode_since = self.now
        if mode is Mode.MOVING:
            self.decision = None
            self.progress_start = None
            self.column = None

    def start_settling(self) -> None:
        self.set_mode(Mode.SETTLING)
        self.settle_started, self.settle_position = self.now, None
        self.settle_samples = []

    def fail(self, reason: str, rows: Sequence[int], log: list) -> None:
        rows = tuple(int(r) for r in rows)
        self.failure = (reason, rows)
        self.set_mode(Mode.FAILED)
        log.append(("error", "failed: " + reason + "; out of tolerance: "
                    + ", ".join(f"'{self.names[r]}' {abs(self.goals[r] - self.positions[r]) * 1e6:.2f} um"
                                for r in rows)))

    def at_rest(self) -> bool:
        """Settling is over: ``settle_time`` passed and the motors have stopped (the mean position over
        the last half of the rest differs from the first half's by less than the noise allows), or
        ``SETTLE_EXTENSIONS`` settle times passed (thermal noise never stops)."""
        c = self.settings
        elapsed = self.now - self.settle_started
        if elapsed < c.settle_time:
            return False
        if elapsed >= SETTLE_EXTENSIONS * c.settle_time:
            return True
        times = np.array([t for t, _ in self.settle_samples])
        points = np.array([p for _, p in self.settle_samples])
        recent = times >= self.now - 0.5 * c.settle_time
        earlier = (times < self.now - 0.5 * c.settle_time) & (times >= self.now - c.settle_time)
        if not recent.any() or not earlier.any():
            return True
        shift = np.abs(points[recent].mean(axis=0) - points[earlier].mean(axis=0))
        return bool(np.all(shift <= max(0.05 * c.goal_tolerance, 0.5 * c.position_noise)))

    def settled_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Error by the mean of the measured positions over the last half of the rest (camera
        noise), and how far that mean may be off: three standard errors, from the samples' own
        spread (the camera's noise and what the motors still drift), or three ``position_noise``
        where there are fewer than two samples.  A motor counts as placed only if its error plus
        this stays within tolerance: a mean 1.9 um off by a few noisy frames is not a motor
        within 2 um (runs had ended `done` with the truth 2.0-2.1 um off)."""
        half = self.now - 0.5 * self.settings.settle_time
        recent = np.array([p for t, p in self.settle_samples if t >= half] or [self.positions])
        if len(recent) >= 2:
            uncertainty = 3.0 * recent.std(axis=0, ddof=1) / math.sqrt(len(recent))
        else:
            uncertainty = np.full(recent.shape[1], 3.0 * self.settings.position_noise)
        return self.goals - recent.mean(axis=0), uncertainty

    def update_reached(self, error: np.ndarray, uncertainty: np.ndarray | float = 0.0) -> np.ndarray:
        """Which motors are within tolerance now (and since when), ``uncertainty`` included."""
        inside = np.abs(error) + uncertainty <= self.settings.goal_tolerance
        self.reached_time[inside & ~self.reached] = self.now
        self.reached_time[~inside] = math.nan
        self.reached = inside
        return inside

    def finish_if_placed(self, error: np.ndarray, uncertainty: np.ndarray, log: list) -> bool:
        """After a rest: done if every motor is within tolerance by the measured positions, their
        uncertainty included (see ``settled_error``)."""
        tolerance = self.settings.goal_tolerance
        if self.update_reached(error, uncertainty).all():
            log.append(("info", f"every motor within {tolerance * 1e6:g} um of its goal: done"))
            self.set_mode(Mode.DONE)
            return True
        return False

    # simultaneous --------------------------------------------------------------------------------
    def step_simultaneous(self, error: np.ndarray, log: list) -> Step:
        c = self.settings
        slot = 1.0 / c.control_rate
        if self.mode is Mode.SETTLING:
            self.settle_samples.append((self.now, self.positions))
            if not self.at_rest():
                return self.output(self.rest, log)
            settled, uncertainty = self.settled_error()
            if self.finish_if_placed(settled, uncertainty, log):
                return self.output(self.rest, log)
            out = np.flatnonzero(~self.reached)  # as finish_if_placed judged them
            if self.corrections >= c.max_corrections:
                self.fail(f"still out of tolerance after {c.max_corrections} corrections", out, log)
                return self.output(self.rest, log)
            self.corrections += 1
            log.append(("info", f"correction {self.corrections} of {c.max_corrections}: "
                        + ", ".join(f"'{self.names[r]}' {settled[r] * 1e6:+.2f} +- {uncertainty[r] * 1e6:.2f} um"
                                   for r in out)))
            self.set_mode(Mode.MOVING)
        if self.columns.size == 0:
            self.fail(f"no frequency up to max_frequency {c.max_frequency:g} Hz moves any motor at "
                      f"{self.model_table.amplitude:g} T", tuple(range(len(self.names))), log)
            return self.output(self.rest, log)
        largest = float(np.abs(error).max())
        plan = self.plan(error, final=largest <= c.final_approach)
        if not plan.exact:
            stuck = np.flatnonzero(np.abs(plan.residual) > c.goal_tolerance)
            if not self.plan_warned:
                self.plan_warned = True
                log.append(("warning", "no exact schedule (velocity matrix rank short, or a sense missing): "
                            "best least-squares placement; it leaves "
                            + ", ".join(f"'{self.names[r]}' {plan.residual[r] * 1e6:+.2f} um" for r in stuck)))
            if plan.total_time < 2 * slot and stuck.size:
                self.fail("cannot be placed independently (least-squares placement reached)", stuck, log)
                return self.output(self.rest, log)
        nothing_left = plan.total_time < 2 * slot  # what is left is below what the slots can resolve
        if largest <= c.fleet_stop_fraction * c.goal_tolerance or nothing_left or plan.times.size == 0:
            self.start_settling()
            return self.output(self.rest, log)
        if self.column is None or self.column not in plan.columns[plan.times >= slot]:
            self.column = int(plan.columns[np.argmax(plan.times)])
            log.append(("info", f"plan {plan.total_time:.1f} s on {plan.times.size} frequencies; "
                                f"{self.table.frequencies[self.column]:+.2f} Hz next, largest error "
                                f"{largest * 1e6:.2f} um"))
        velocity = self.learned_table.velocity[:, self.column]
        decision = Decision(float(self.table.frequencies[self.column]), float(np.abs(velocity).max()),
                            math.nan, float(np.abs(velocity).min()), self.column)
        self.decision = decision
        return self.output(decision.frequency, log, decision)

    def plan(self, error: np.ndarray, final: bool = False) -> Plan:
        """Minimum-time dwell times for ``error`` on the learned table (not the robust one: the
        columns the plan runs at are corrected by what they were seen to do).

        An LP basis's optimality does not depend on the right-hand side, so while the table is
        unchanged and the last optimal basis B keeps B^-1 error >= 0, that is the new optimum
        (re-planned every slot at the cost of one small solve); otherwise HiGHS solves afresh.

        In the ``final`` approach the motors within ``final_band`` of their goals only have to stay
        within it (:func:`~.lp.dwell_times`' band; solved afresh every slot): the exact 8-frequency
        vertex for a few um of error is a few seconds of short dwells whose switches kick the
        motors and whose re-plans chase the camera noise, so it rarely converges."""
        band = self.settings.final_band
        if final and band > 0 and np.any(np.abs(error) <= band):
            self.basis = None
            plan = dwell_times(self.learned_table.velocity, error, self.columns, band=band)
            if plan.exact:
                return plan
        if self.basis is not None:
            columns, inverse = self.basis
            times = inverse @ error
            if np.all(times >= 0):
                keep = times > 0
                return Plan(columns[keep], times[keep], np.zeros_like(error), True)
        plan = dwell_times(self.learned_table.velocity, error, self.columns)
        self.basis = None
        if plan.exact and plan.columns.size == error.size:
            matrix = self.learned_table.velocity[:, plan.columns]
            if np.linalg.cond(matrix) < 1e12:
                self.basis = (plan.columns, np.linalg.inv(matrix))
        return plan

    # sequential ----------------------------------------------------------------------------------
    def step_sequential(self, error: np.ndarray, log: list) -> Step:
        c = self.settings
        tolerance = c.goal_tolerance
        if self.mode is Mode.MOVING:
            e = error[self.selected]
            if abs(e) <= c.stop_fraction * tolerance:
                log.append(("info", f"'{self.names[self.selected]}' reached its goal ({abs(e) * 1e6:.2f} um off); "
                                    f"resting the field at {self.rest:g} Hz"))
                self.start_settling()
                return self.output(self.rest, log)
            decision = self.decide(e, log)
            if decision is None:
                self.unplaceable[self.selected] = (f"cannot move {'forward' if e > 0 else 'backward'} with selectivity "
                                                   f">= {c.min_selectivity:g} below {c.max_frequency:g} Hz")
                log.append(("error", f"'{self.names[self.selected]}' {self.unplaceable[self.selected]}; skipping it"))
                self.start_settling()
                self.corrections = c.max_corrections  # no correction of a move that cannot be made
                return self.output(self.rest, log)
            self.log_decision(decision, e, log)
            self.decision = decision
            return self.output(decision.frequency, log, decision)
        # settling
        self.settle_samples.append((self.now, self.positions))
        moving = self.still_settling(error[self.selected], tolerance)
        if moving or self.now - self.mode_since < c.settle_time or not self.at_rest():
            return self.output(self.rest, log)  # every motor, not only the selected one, must have stopped
        settled, uncertainty = self.settled_error()
        self.update_reached(settled, uncertainty)
        off = abs(settled[self.selected])
        short = not self.reached[self.selected]  # not placed for sure
        if short and self.corrections < c.max_corrections and self.selected not in self.unplaceable:
            self.corrections += 1
            log.append(("info", f"'{self.names[self.selected]}' settled {off * 1e6:.2f} um from its goal; "
                                f"correction {self.corrections} of {c.max_corrections}"))
            self.set_mode(Mode.MOVING)
            return self.output(self.rest, log)
        if short and self.selected not in self.unplaceable:
            log.append(("warning", f"'{self.names[self.selected]}' still {off * 1e6:.2f} um from its goal after "
                                   f"{c.max_corrections} corrections; moving on (a later pass returns to it)"))
        self.corrections = 0
        following = self.next_motor(settled, start=self.selected + 1)
        if following is None:
            if not self.finish_if_placed(settled, uncertainty, log):  # only unplaceable motors are left
                out = np.flatnonzero(~self.reached)
                self.fail("; ".join(f"'{self.names[r]}' {self.unplaceable.get(r, 'out of tolerance')}" for r in out),
                          out, log)
        elif following == "passes":
            self.finish_if_placed(settled, uncertainty, log)
            out = np.flatnonzero(~self.reached)
            self.fail(f"gave up after {c.max_passes} passes", out, log)
        else:
            self.selected = following
            self.set_mode(Mode.MOVING)
        return self.output(self.rest, log)

    def still_settling(self, error: float, tolerance: float) -> bool:
        """True while the selected motor is still moving after its move stopped (its re-locking kick,
        up to R |A_j| pi); the rest restarts while it moved more than 1 % of the tolerance plus the
        measurement noise, for at most ``SETTLE_EXTENSIONS`` settling times."""
        limit = 0.01 * tolerance + 2 * self.settings.position_noise
        moved = self.settle_position is not None and abs(error - self.settle_position) > limit
        self.settle_position = error
        if moved and self.now - self.settle_started < SETTLE_EXTENSIONS * self.settings.settle_time:
            self.mode_since = self.now
            return True
        return False

    def next_motor(self, error: np.ndarray, start: int):
        """The next placeable motor (cyclic from ``start``) out of tolerance; a wrap-around starts a
        new pass; "passes" when they are used up."""
        count = len(self.names)
        out = np.abs(error) > self.settings.goal_tolerance
        for offset in range(count):
            row = (start + offset) % count
            if out[row] and row not in self.unplaceable:
                if start + offset >= count and self.mode is not Mode.WAITING:
                    self.passes += 1
                    if self.passes > self.settings.max_passes:
                        return "passes"
                return row
        return None

    def decide(self, error: float, log: list) -> Decision | None:
        """The selected motor's frequency: one band and sense per move (the run of good frequencies
        around the most selective one), chosen afresh at a new move or an overshoot; within it the
        speed follows |error| / approach_time."""
        c = self.settings
        sign = math.copysign(1.0, error)
        self.check_progress(error, log)
        allowed = ~self.blocked[self.selected]
        if self.region is None or self.region_sign != sign or self.region_motor != self.selected:
            best = choose_frequency(self.table, self.selected, error, math.inf, selectivity_target=c.selectivity_target,
                                    min_speed=c.min_speed, min_selectivity=c.min_selectivity, region=allowed)
            if best is None:
                return None
            mask = candidate_mask(self.table, self.selected, error, c.min_speed) & allowed
            self.region, self.region_sign, self.region_motor = run_around(mask, best.index), sign, self.selected
            self.decision = None
            self.progress_start = None
        cap = max(abs(error) / c.approach_time, c.min_speed)
        previous = self.decision.frequency if self.decision is not None else None
        return choose_frequency(self.table, self.selected, error, cap, selectivity_target=c.selectivity_target,
                                min_speed=c.min_speed, min_selectivity=c.min_selectivity, region=self.region,
                                previous=previous)

    def check_progress(self, error: float, log: list) -> None:
        """A frequency that does not move the motor as predicted (below ``progress_fraction`` of the
        predicted progress over ``progress_window``) is blocked for it (both senses, +- robustness)."""
        c, now, decision = self.settings, self.now, self.decision
        if decision is None:
            self.progress_start = None
            return
        drifted = self.progress_start is not None and abs(decision.frequency - self.progress_start[2]) > (
            c.robustness * abs(self.progress_start[2]) + c.frequency_resolution)
        if self.progress_start is None or drifted:
            self.progress_start = (now, abs(error), decision.frequency)
            return
        started, distance, _ = self.progress_start
        elapsed = now - started
        if elapsed < c.progress_window:
            return
        predicted = abs(decision.velocity) * elapsed
        progress = distance - abs(error)
        self.progress_start = (now, abs(error), decision.frequency)
        if progress >= c.progress_fraction * min(predicted, distance):
            return
        frequency = abs(decision.frequency)
        width = max(c.robustness * frequency, 2 * c.frequency_resolution)
        self.blocked[self.selected] |= np.abs(np.abs(self.table.frequencies) - frequency) <= width
        self.region = None
        log.append(("warning", f"'{self.names[self.selected]}' moved {progress * 1e6:+.2f} um toward its goal in "
                               f"{elapsed:.2g} s at {decision.frequency:+.2f} Hz; the model predicted "
                               f"{predicted * 1e6:.2f} um: avoiding |F| = {frequency - width:.2f}.."
                               f"{frequency + width:.2f} Hz for it"))

    def log_decision(self, decision: Decision, error: float, log: list) -> None:
        previous = self.decision
        if (previous is not None and abs(previous.frequency - decision.frequency) < 0.25
                and getattr(self, "_logged_motor", None) == self.selected):
            return
        self._logged_motor = self.selected
        log.append(("info", f"'{self.names[self.selected]}' {error * 1e6:+.2f} um from goal -> "
                            f"{decision.frequency:+.2f} Hz: predicted {decision.velocity * 1e6:+.3f} um/s, others <= "
                            f"{decision.others * 1e6:.3f} um/s (selectivity {selectivity_text(decision.selectivity)})"))

    # learning ------------------------------------------------------------------------------------
    def identification_sweep(self) -> list[tuple[int, float]]:
        """(column, end stamp) pairs, +F then -F (no net travel) at each of: every motor's fastest
        frequency (``identify_points`` 0), or ``identify_points`` frequencies evenly spread over the
        positive half of the LP's offered columns (a calibration of the fleet where its plans run)."""
        table, c = self.model_table, self.settings
        if c.identify_points:
            offered = self.columns[table.frequencies[self.columns] > 0]
            peaks = offered[np.unique(np.linspace(0, offered.size - 1, min(c.identify_points, offered.size))
                                      .round().astype(int))] if offered.size else offered
        else:
            positive = np.flatnonzero(table.frequencies > 0)
            peaks = np.unique(positive[np.argmax(np.abs(table.velocity[:, positive]), axis=1)])
        size = table.frequencies.size
        sweep, end = [], self.now
        for column in peaks:
            for index in (int(column), int(size - 1 - column)):
                end += c.identify_dwell
                sweep.append((index, end))
        return sweep

    def track_segment(self) -> None:
        """Cut the command history into constant-frequency segments for the learner."""
        if not self.settings.learn or self.now is None:
            return
        segment = self.segment
        if segment is not None and segment["frequency"] == self.command:
            if segment["start"] is None and self.now >= segment["since"] + LEARN_TRANSIENT:
                segment["start"], segment["from"] = self.now, self.positions
            elif segment["start"] is not None and self.now - segment["start"] >= SEGMENT_LENGTH:
                self.close_segment()
                self.segment = {"frequency": self.command, "since": self.now, "start": self.now,
                                "from": self.positions}
            return
        if segment is not None:
            self.close_segment()
        self.segment = {"frequency": self.command, "since": self.now, "start": None, "from": None}

    def close_segment(self) -> None:
        segment = self.segment
        if segment is not None and segment["start"] is not None and self.now > segment["start"]:
            duration, moved = self.now - segment["start"], self.positions - segment["from"]
            self.measurements.append(self.model_table.amplitude, segment["frequency"], duration, moved)
            self.file_segment(segment["frequency"], self.omega, duration, moved)

    def file_segment(self, frequency: float, omega: float, duration: float, moved: np.ndarray) -> None:
        """One measured segment to the learner, at the current table (its coupling and columns)."""
        column = int(np.argmin(np.abs(self.model_table.frequencies - frequency)))
        gap = abs(self.model_table.frequencies[column] - frequency)
        coupling = 0.0 if self.coupling is None else self.coupling[:, column] * duration
        self.learner.observe(frequency, omega, duration, moved - coupling)
        if gap <= self.settings.frequency_resolution:
            self.learner.observe_column(column, duration, moved)

    def feed_learner(self, log: list) -> None:
        """A new learner (a loaded calibration, another form) learns from every measured segment.
        Segments at the table's amplitude (within AMPLITUDE_TOLERANCE) are filed as they were measured; at another
        amplitude they enter the fit at their own Omega_B (Eq 15) but not the table's columns, and
        not at all when the table's model is not the learner's form (its coupling is the table's)."""
        self.learner_fed = True
        record, amplitude = self.measurements, self.model_table.amplitude
        here = np.abs(record.field_amplitude - amplitude) <= AMPLITUDE_TOLERANCE * amplitude
        used = here | (self.coupling is None)
        for k in np.flatnonzero(used):
            if here[k]:
                self.file_segment(record.frequency[k], self.omega, record.duration[k], record.displacement[k])
            else:  # Omega_B at its own amplitude (Eq 15)
                self.learner.observe(record.frequency[k], self.fleet.omega_per_tesla * record.field_amplitude[k],
                                     record.duration[k], record.displacement[k])
        skipped = record.count - int(used.sum())
        log.append(("info", f"learning from {int(used.sum())} measured segments"
                            + (" (an identification sweep among them)" if record.identified else "")
                            + (f"; {skipped} at another field amplitude left out: the {self.settings.model} table's "
                               "coupling is known at this one only" if skipped else "")))
        if self.settings.learn and used.any():
            self.fit(log, force=True)

    def observe(self, log: list) -> None:
        """Re-fit the fleet every FIT_INTERVAL; not during the identification sweep, whose commands
        are fixed in advance: its one fit comes when the sweep ends (``fit(force=True)``)."""
        if self.mode is Mode.IDENTIFYING:
            return
        if self.settings.learn and (self.last_fit is None or self.now - self.last_fit >= FIT_INTERVAL):
            self.fit(log)

    def fit(self, log: list, force: bool = False) -> None:
        if not self.settings.learn or self.learner.count == 0:
            return
        before = self.learner.scale.copy()
        self.learner.fit()
        self.last_fit = self.now
        self.rebuild_learned()
        changed = np.abs(self.learner.scale - before) >= 0.02
        edge = self.learner.at_search_edge() & ~self.edge_warned
        if edge.any():
            self.edge_warned |= edge
            low, high = SCALES[0], SCALES[-1]
            log.append(("info", "learned step-out scales at the edge of the searched range "
                        f"(x{low:.2f}-x{high:.2f}): " + ", ".join(f"'{self.names[r]}'" for r in np.flatnonzero(edge))
                        + ": the fit would go further (the motor differs from its design by that much, or the "
                        "fitted form takes up what it cannot follow, or motion is filed under frequencies the "
                        "field did not have yet: commands reaching it late, the selector's max_pose_age)"))
        if force or changed.any():
            rows = range(len(self.names)) if force else np.flatnonzero(changed)
            lines = self.learner.describe(self.names)
            log.append(("info", f"learned from {self.learner.count} segments: " + "; ".join(lines[r] for r in rows)))
