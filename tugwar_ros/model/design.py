"""Inverse design, Eqs (39)-(43): a motor whose decoupled profile passes prescribed points.

The designer prescribes N transition points (f_i, U_i) with f strictly increasing and a common
pitch angle theta.  Eq (32) with all helices sorted by f_i gives, for l = 2..N,

    A_{l-1} = (S f_l - U_l - sum_{k<l-1} A_k sqrt(f_l^2 - f_k^2)) / sqrt(f_l^2 - f_{l-1}^2),

where S = sum_j A_j = U_1 / f_1 (Eq 33).  U_1 = 0 is the paper's tug-of-war design, Eq (39);
then A_N = S - sum_{j<N} A_j (Eq 40).  With n_j R_j = a for every helix, Eq (38) in its corrected
form (paper-notes: the denominator is N (rho cos^2 + sin^2), Eq 41) inverts to
h_j = sign(A_j), R_j = N |A_j| (rho c^2 + s^2) / ((1 - rho) s c), n_j = a / R_j (Eq 42), and M_j
tunes each f_j through Eq (43).  The constant a drops out of every nondimensional result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.motor import DEFAULT_DRAG_RATIO, HELIX_RANGES, Helix, Motor
from tugwar_ros.validation import Range

DEFAULT_TURNS_RADIUS = 5.0
DESIGN_DRAG_RATIO = Range(0.0, 1.0, low_open=True, high_open=True)  # rho = 1 has no propulsion to design with
TURNS_RADIUS = Range(0.0, low_open=True)
FIRST_FREQUENCY = Range(0.0, low_open=True)


@dataclass(frozen=True)
class Prescription:
    """What the designer asks for: transition points and the shared geometry."""

    frequencies: tuple[float, ...]
    velocities: tuple[float, ...]
    pitch_angle: float
    drag_ratio: float = DEFAULT_DRAG_RATIO
    turns_radius: float = DEFAULT_TURNS_RADIUS  # a = n_j R_j, Eq (41)

    def validate(self) -> None:
        f, u = np.asarray(self.frequencies, float), np.asarray(self.velocities, float)
        if f.size == 0 or f.size != u.size:
            raise TugwarInputError(
                f"design: {f.size} frequencies and {u.size} velocities; allowed: the same number, at least one")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(u))):
            raise TugwarInputError("design: frequencies and velocities must be finite numbers")
        FIRST_FREQUENCY.check(float(f[0]), "design", "frequency f_1")
        steps = np.diff(f)
        if np.any(steps <= 0):
            bad = int(np.argmax(steps <= 0)) + 2
            raise TugwarInputError(
                f"design: frequencies are not strictly increasing at f_{bad} = {f[bad - 1]:g} "
                f"(after f_{bad - 1} = {f[bad - 2]:g}); allowed: 0 < f_1 < f_2 < ... < f_N")
        HELIX_RANGES["pitch_angle"].check(self.pitch_angle, "design", "pitch_angle")
        DESIGN_DRAG_RATIO.check(self.drag_ratio, "design", "drag_ratio")
        TURNS_RADIUS.check(self.turns_radius, "design", "turns_radius")


def propulsion_for(frequencies, velocities) -> np.ndarray:
    """script-A_j (in stepping-out order) that put Eq (32) through the prescribed points (Eqs 39, 40)."""
    f, u = np.asarray(frequencies, float), np.asarray(velocities, float)
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below, in one line
        squares = f**2
        gaps = np.diff(squares)  # f_l^2 - f_{l-1}^2: Eq (39) divides by its root
    if not np.all(np.isfinite(gaps) & (gaps > 0)):
        k = int(np.argmax(~(np.isfinite(gaps) & (gaps > 0)))) + 2  # the paper's l
        raise TugwarInputError(
            f"design: f_{k - 1} = {f[k - 2]:g} and f_{k} = {f[k - 1]:g} are too small, too large or too close "
            f"together: f_{k}^2 - f_{k - 1}^2 = {gaps[k - 2]:g} in doubles, and Eq (39) divides by its root; "
            "allowed: transition frequencies whose squares differ (f within ~1e-150 .. 1e150)")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        total = u[0] / f[0]  # Eq (33): U_1 = f_1 sum_j A_j
        propulsion = np.zeros(f.size)
        for k in range(1, f.size):  # Eq (39) (the paper's l), generalized to U_1 != 0; each step needs the previous
            earlier = np.sqrt(squares[k] - squares[: k - 1]) @ propulsion[: k - 1]
            propulsion[k - 1] = (total * f[k] - u[k] - earlier) / math.sqrt(gaps[k - 1])
        propulsion[-1] = total - propulsion[:-1].sum()  # Eq (40)
    if not np.all(np.isfinite(propulsion)):
        raise TugwarInputError(
            "design: the coefficients script-A_j of Eqs (39)-(40) overflow: the transition frequencies are too small "
            "or too close together for the velocities; allowed: points whose Eq (39) coefficients are finite "
            "(larger or farther apart frequencies, or smaller velocities)")
    return propulsion


def design_motor(prescription: Prescription, name: str = "design") -> Motor:
    """Eqs (39)-(43): the motor file for ``prescription``; raises on a non-physical design."""
    prescription.validate()
    f = np.asarray(prescription.frequencies, float)
    propulsion = propulsion_for(f, prescription.velocities)
    count, rho, a = f.size, prescription.drag_ratio, prescription.turns_radius
    s, c = math.sin(prescription.pitch_angle), math.cos(prescription.pitch_angle)
    scale = np.abs(propulsion).max()
    for j, value in enumerate(propulsion, start=1):
        if abs(value) <= 1e-9 * max(scale, 1e-300):
            raise TugwarInputError(
                f"design: helix {j} comes out with script-A_{j} = {value:.3g}, i.e. radius 0 and infinitely "
                "many turns (non-physical); allowed: prescriptions whose Eq (39)-(40) coefficients are all "
                "nonzero - move U or f of a neighbouring transition point")
    chirality = np.sign(propulsion).astype(int)
    radius = count * np.abs(propulsion) * (rho * c**2 + s**2) / ((1 - rho) * s * c)  # Eq (42)
    turns = a / radius
    wire_radius = 1.0
    # Eq (43): M_i = f_i [R_i^2 (rho s^2 + c^2) - h_i (1 - rho) s c R_i A_i] / r_i^2
    with np.errstate(over="ignore", invalid="ignore"):
        magnetization = f * (radius**2 * (rho * s**2 + c**2) - chirality * (1 - rho) * s * c * radius * propulsion)
    magnetization = magnetization / wire_radius**2
    if not np.all(np.isfinite(radius) & np.isfinite(magnetization)):
        raise TugwarInputError(
            "design: the helices of Eqs (42)-(43) overflow (radius or magnetization beyond 1e308): the transition "
            "frequencies are too small or too close together for the velocities; allowed: points whose design is "
            "finite (larger or farther apart frequencies, or smaller velocities)")
    helices = tuple(
        Helix(chirality=int(h), pitch_angle=prescription.pitch_angle, turns=float(n), radius=float(r),
              wire_radius=wire_radius, magnetization=float(m))
        for h, n, r, m in zip(chirality, turns, radius, magnetization)
    )
    points = ", ".join(f"({fi:g}, {ui:g})" for fi, ui in zip(f, prescription.velocities))
    return Motor(name=name, helices=helices, drag_ratio=rho,
                 description=f"inverse design (Eqs 39-43) through (f, U) = {points}")
