"""How far the coupled model lands from a design's prescription (design then simulate)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tugwar_ros.model.analytic import decoupled_velocity, transition_points
from tugwar_ros.model.coefficients import motor_coefficients
from tugwar_ros.model.coupled import coupled_velocity, locking_frequency
from tugwar_ros.model.design import Prescription
from tugwar_ros.model.motor import Motor


@dataclass(frozen=True)
class DesignReport:
    prescribed_frequencies: np.ndarray
    prescribed_velocities: np.ndarray
    decoupled_at_points: np.ndarray  # Eq (32) of the designed motor: equals the prescription
    coupled_at_points: np.ndarray  # Eq (18) averaged at the prescribed f_i
    coupled_first_transition: float  # exact locking limit of Eq (18), to compare with f_1
    grid: np.ndarray
    decoupled_curve: np.ndarray
    coupled_curve: np.ndarray

    @property
    def point_deviation(self) -> float:
        return float(np.abs(self.coupled_at_points - self.prescribed_velocities).max())

    @property
    def curve_deviation(self) -> float:
        return float(np.abs(self.coupled_curve - self.decoupled_curve).max())

    def text(self) -> str:
        lines = ["verification: the designed motor, simulated with the coupled model (Eq 18)",
                 "    f_i   U_i prescribed   U_i decoupled (Eq 32)   U coupled at f_i"]
        for f, u, d, c in zip(self.prescribed_frequencies, self.prescribed_velocities,
                              self.decoupled_at_points, self.coupled_at_points):
            lines.append(f"{f:7.4g}   {u:14.4f}   {d:21.4f}   {c:16.4f}")
        lines.append(f"coupled first transition (all helices synchronous below it): f = "
                     f"{self.coupled_first_transition:.4f} (prescribed f_1 = {self.prescribed_frequencies[0]:g})")
        lines.append(f"largest |coupled - prescribed| at the transition points: {self.point_deviation:.4f} "
                     "(the coupling shifts each transition a little, and U jumps like a square root there)")
        lines.append(f"largest |coupled - decoupled| over 0 < f <= {self.grid[-1]:.4g}: {self.curve_deviation:.4f}")
        return "\n".join(lines)


def verify_design(motor: Motor, prescription: Prescription, points: int = 121) -> DesignReport:
    coefficients = motor_coefficients([motor])
    f = np.asarray(prescription.frequencies, float)
    grid = np.linspace(0.0, 1.5 * f[-1], points)[1:]
    decoupled_points = transition_points(coefficients).velocities
    coupled = coupled_velocity(coefficients, np.concatenate([f, grid]))
    return DesignReport(
        prescribed_frequencies=f,
        prescribed_velocities=np.asarray(prescription.velocities, float),
        decoupled_at_points=decoupled_points,
        coupled_at_points=coupled.velocity[0, : f.size],
        coupled_first_transition=float(locking_frequency(coefficients)[0]),
        grid=grid,
        decoupled_curve=decoupled_velocity(coefficients, grid)[0],
        coupled_curve=coupled.velocity[0, f.size:],
    )
