"""One case at a time with scipy's ``solve_ivp``: the yardstick for the batched coupled model.

``reference_velocity`` integrates Eq (18) in phase-lag form with a tight-tolerance adaptive
solver and a long window, averaged with the same smooth bump weight as
:mod:`tugwar_ros.model.coupled` (the weighted integrals ride along as extra ODE components, so
the solver controls their error too).  ``naive_velocity`` is the textbook way: integrate the
helix angles Theta_i and divide their advance over a window by its length.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from tugwar_ros.model.coefficients import MotorCoefficients
from tugwar_ros.model.coupled import bump
from tugwar_ros.model.motor import Helix, Motor

# the ranges of the test family: helices per motor, pitch angle (rad), turns, radius, magnetization
FAMILY_HELICES, FAMILY_PITCH, FAMILY_TURNS, FAMILY_RADIUS, FAMILY_MAGNETIZATION = (2, 4), (0.3, 1.2), (1, 16), \
    (0.3, 2.0), (0.3, 15.0)


def random_family(count: int, rng: np.random.Generator) -> list[Motor]:
    """``count`` random motors for testing the coupled model on more than the paper's designs.

    Each has 2-4 helices of random chirality; pitch angle, turns and radius uniform in their
    ranges, magnetization log-uniform in 0.3-15, so that weak helices (dragged along by strong
    ones, or locked while the others slip) are common.
    """
    motors = []
    for number in range(count):
        helices = []
        for _ in range(int(rng.integers(FAMILY_HELICES[0], FAMILY_HELICES[1] + 1))):
            helices.append(Helix(
                chirality=int(rng.choice([-1, 1])),
                pitch_angle=float(rng.uniform(*FAMILY_PITCH)),
                turns=float(rng.uniform(*FAMILY_TURNS)),
                magnetization=float(np.exp(rng.uniform(*np.log(FAMILY_MAGNETIZATION)))),
                radius=float(rng.uniform(*FAMILY_RADIUS)),
            ))
        motors.append(Motor(f"family_{number}", tuple(helices)))
    return motors


def _case(coefficients: MotorCoefficients, row: int):
    mask = coefficients.mask[row]
    response = coefficients.response[row][np.ix_(mask, mask)]
    return response, coefficients.propulsion[row, mask]


def reference_velocity(coefficients: MotorCoefficients, row: int, frequency: float, *,
                       settle: float = 200.0, window: float = 2000.0, rtol: float = 1e-9,
                       method: str = "DOP853") -> float:
    """<U_hat> of motor ``row`` at ``frequency`` (Eqs 18, 23), bump-weighted over a long window."""
    response, propulsion = _case(coefficients, row)
    magnitude, count = abs(float(frequency)), propulsion.size
    if magnitude == 0.0:
        return 0.0

    def rhs(t, state):
        lag_rate = magnitude - response @ np.sin(state[:count])
        weight = float(bump(np.asarray((t - settle) / window)))
        return np.concatenate([lag_rate, weight * lag_rate, [weight]])

    solution = solve_ivp(rhs, (0.0, settle + window), np.zeros(2 * count + 1), method=method,
                         rtol=rtol, atol=rtol * 1e-3)
    final = solution.y[:, -1]
    mean_lag_rate = final[count:2 * count] / final[-1]
    return float(np.sign(frequency) * propulsion @ (magnitude - mean_lag_rate))


def naive_velocity(coefficients: MotorCoefficients, row: int, frequency: float, *,
                   settle: float = 50.0, window: float = 200.0, rtol: float = 1e-6) -> float:
    """<U_hat> the plain way: RK45 on the helix angles (Eq 18), Eq (23) averaged over a window."""
    response, propulsion = _case(coefficients, row)
    count = propulsion.size

    def rhs(t, angle):
        return response @ np.sin(frequency * t - angle)

    solution = solve_ivp(rhs, (0.0, settle + window), np.zeros(count), rtol=rtol, atol=rtol * 1e-3,
                         t_eval=[settle, settle + window])
    advance = solution.y[:, 1] - solution.y[:, 0]
    return float(propulsion @ advance / window)
