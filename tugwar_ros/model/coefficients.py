"""Resistive-force coefficients and the coupling matrix of a batch of motors (Eqs 19-25, 28).

Motors with different helix counts are stacked into padded arrays of shape (motors, max_helices)
with a boolean ``mask``; padded slots carry no drag, no magnetization and an identity row in the
coupling matrix, so they neither move nor contribute to the velocity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tugwar_ros.model.motor import HELIX_FIELDS, Helix, Motor


@dataclass(frozen=True)
class HelixArrays:
    """Design features of a batch of motors as padded (motors, max_helices) arrays."""

    chirality: np.ndarray
    pitch_angle: np.ndarray
    turns: np.ndarray
    radius: np.ndarray
    wire_radius: np.ndarray
    magnetization: np.ndarray
    drag: np.ndarray
    drag_ratio: np.ndarray  # (motors,)
    mask: np.ndarray  # True where a real helix sits

    @classmethod
    def from_motors(cls, motors: Sequence[Motor]) -> HelixArrays:
        count = len(motors)
        width = max(motor.helix_count for motor in motors)
        mask = np.zeros((count, width), dtype=bool)
        # neutral padding: a valid geometry that the mask then switches off
        values = {name: np.ones((count, width)) for name in HELIX_FIELDS}
        values["pitch_angle"][:] = np.pi / 4
        for row, motor in enumerate(motors):
            mask[row, : motor.helix_count] = True
            for name in HELIX_FIELDS:
                values[name][row, : motor.helix_count] = [getattr(h, name) for h in motor.helices]
        drag_ratio = np.array([motor.drag_ratio for motor in motors], dtype=float)
        return cls(drag_ratio=drag_ratio, mask=mask, **values)

    def motor(self, row: int, name: str) -> Motor:
        """Rebuild one row as a :class:`Motor` (for writing a realization to a file)."""
        helices = [
            Helix(**{f: (int(getattr(self, f)[row, k]) if f == "chirality" else float(getattr(self, f)[row, k]))
                     for f in HELIX_FIELDS})
            for k in np.flatnonzero(self.mask[row])
        ]
        return Motor(name=name, helices=tuple(helices), drag_ratio=float(self.drag_ratio[row]))


@dataclass(frozen=True)
class MotorCoefficients:
    """Everything the models need, for a batch of motors.

    Attributes (shapes: M motors, N = max helices):
        propulsion: script-A_j of Eq (24), (M, N); U_hat = sum_j propulsion_j dTheta_j/dtau (Eq 23).
        coupling: alpha of Eq (19)/(25), (M, N, N), symmetric.
        torque: M_hat_i V_hat_i, magnetic torque amplitude per helix, (M, N).
        critical_frequencies: f_i of Eq (28), (M, N), in helix order (not sorted).
        response: alpha^-1 diag(M V), (M, N, N): dTheta/dtau = response @ sin(field - Theta) (Eq 18).
        mask: (M, N) real helices.
        isolated_gain, correction: alpha = diag(D) + B A^T is a rank-one update of a diagonal, so
            response @ x = g*x - c (A . (g*x)) with g = M V / D (``isolated_gain``) and
            c = (B / D) / (1 + A . (B / D)) (``correction``), Sherman-Morrison; O(N), not O(N^2).
    """

    propulsion: np.ndarray
    coupling: np.ndarray
    torque: np.ndarray
    critical_frequencies: np.ndarray
    response: np.ndarray
    mask: np.ndarray
    isolated_gain: np.ndarray
    correction: np.ndarray

    @property
    def propulsion_sum(self) -> np.ndarray:
        """sum_j script-A_j: the low-frequency slope of U_hat(f); zero is the balance of Eq (34)."""
        return self.propulsion.sum(axis=-1)


def arc_length(helices: HelixArrays) -> np.ndarray:
    """Delta s_hat = 2 pi n R_hat / sin(theta), (M, N)."""
    return 2 * np.pi * helices.turns * helices.radius / np.sin(helices.pitch_angle)


def resistance_terms(helices: HelixArrays):
    """(A_hat, B_hat, D_hat) of Eqs (20)-(22), (M, N); zero on padded slots.

    F_i = A_i U + B_i dTheta_i/dtau and T_i = B_i U + D_i dTheta_i/dtau (Eqs 12, 13).
    """
    rho = helices.drag_ratio[:, None]
    sin, cos = np.sin(helices.pitch_angle), np.cos(helices.pitch_angle)
    radius = helices.radius
    drag_on = np.where(helices.mask, helices.drag * arc_length(helices), 0.0)
    force_drag = drag_on * (rho * cos**2 + sin**2)  # A_hat, Eq (20)
    force_torque = -drag_on * radius * helices.chirality * (1 - rho) * sin * cos  # B_hat, Eq (21)
    torque_drag = drag_on * radius**2 * (rho * sin**2 + cos**2)  # D_hat, Eq (22)
    return force_drag, force_torque, torque_drag


def compute_coefficients(helices: HelixArrays) -> MotorCoefficients:
    """Eqs (20)-(22), (24), (19) and (28) for every motor of the batch at once."""
    mask = helices.mask
    force_drag, force_torque, torque_drag = resistance_terms(helices)
    total_force_drag = force_drag.sum(axis=-1, keepdims=True)
    propulsion = -force_torque / total_force_drag  # script-A_j, Eq (24)
    # alpha_ik = D_i delta_ik - B_i B_k / sum A  = D_i delta_ik + B_i script-A_k, Eq (19)
    coupling = force_torque[:, :, None] * propulsion[:, None, :]
    diagonal = np.where(mask, torque_drag, 1.0)  # identity on padded slots keeps alpha invertible
    coupling = coupling + np.eye(mask.shape[1]) * diagonal[:, :, None]
    torque = np.where(mask, helices.magnetization * helices.wire_radius**2 * arc_length(helices), 0.0)  # M V
    critical = np.where(mask, torque / np.diagonal(coupling, axis1=1, axis2=2), 0.0)  # Eq (28)
    response = np.linalg.solve(coupling, np.eye(mask.shape[1]) * torque[:, None, :])
    isolated_gain = torque / diagonal
    ratio = force_torque / diagonal
    correction = ratio / (1.0 + np.einsum("mn,mn->m", propulsion, ratio))[:, None]
    return MotorCoefficients(
        propulsion=propulsion,
        coupling=coupling,
        torque=torque,
        critical_frequencies=critical,
        response=response,
        mask=mask,
        isolated_gain=isolated_gain,
        correction=correction,
    )


def motor_coefficients(motors: Sequence[Motor]) -> MotorCoefficients:
    return compute_coefficients(HelixArrays.from_motors(motors))
