"""What the planner measured of its fleet, kept apart from what it believes (numpy only, no ROS).

Every constant-frequency segment the planner cuts from its commands (field amplitude B, frequency
F, duration d, each motor's measured displacement dz) is a measurement in SI units that does not
depend on any model: :class:`~tugwar_ros.control.learning.FleetLearner` fits its form to them, a
learner of another form (a new ``model``) is fed the same ones, and a calibration file
(:mod:`tugwar_ros.io.calibration_file`) carries them to the next run of the same fleet, so that a
fleet swept once (``identify: true``) is placed at once afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tugwar_ros.control.learning import MAX_SEGMENTS
from tugwar_ros.errors import TugwarInputError


@dataclass
class Measurements:
    """The fleet's observed segments, oldest first (the newest ``MAX_SEGMENTS``, as the learner keeps).

    ``identified``: an identification sweep ran to its end among them (a planner given these runs
    no sweep of its own).
    """

    motor_count: int
    field_amplitude: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,) T
    frequency: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,) Hz, signed
    duration: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,) s
    displacement: np.ndarray | None = None  # (K, M) m along each motor's axis
    identified: bool = False

    def __post_init__(self):
        self.field_amplitude = np.asarray(self.field_amplitude, dtype=float).reshape(-1)
        self.frequency = np.asarray(self.frequency, dtype=float).reshape(-1)
        self.duration = np.asarray(self.duration, dtype=float).reshape(-1)
        displacement = np.zeros((0, self.motor_count)) if self.displacement is None else self.displacement
        self.displacement = np.asarray(displacement, dtype=float).reshape(-1, self.motor_count)
        count = self.frequency.size
        if not (self.field_amplitude.size == self.duration.size == count == self.displacement.shape[0]):
            raise TugwarInputError(
                f"measurements: {self.field_amplitude.size} amplitudes, {count} frequencies, {self.duration.size} "
                f"durations and {self.displacement.shape[0]} displacement rows; allowed: one of each per segment")
        if count > MAX_SEGMENTS:
            self.keep_newest()

    @property
    def count(self) -> int:
        return self.frequency.size

    def append(self, field_amplitude: float, frequency: float, duration: float, displacement: np.ndarray) -> None:
        self.field_amplitude = np.append(self.field_amplitude, field_amplitude)
        self.frequency = np.append(self.frequency, frequency)
        self.duration = np.append(self.duration, duration)
        self.displacement = np.vstack([self.displacement, np.asarray(displacement, dtype=float)[None]])
        if self.count > MAX_SEGMENTS:
            self.keep_newest()

    def keep_newest(self) -> None:
        keep = slice(-MAX_SEGMENTS, None)
        self.field_amplitude, self.frequency = self.field_amplitude[keep], self.frequency[keep]
        self.duration, self.displacement = self.duration[keep], self.displacement[keep]

    def copy(self) -> Measurements:
        return Measurements(self.motor_count, self.field_amplitude.copy(), self.frequency.copy(),
                            self.duration.copy(), self.displacement.copy(), self.identified)
