"""The physics of multi-helical magnetic motors, numpy/scipy only (no ROS).

Equation numbers are those of "Micro-Tug-of-War: A Selective Control Mechanism for Magnetic
Swimmers"; ``docs/paper-notes.md`` lists its misprints, corrected here.
"""

from tugwar_ros.model.analytic import (
    TransitionPoints,
    balance_residual,
    balanced_turns,
    crossover_frequency,
    decoupled_velocity,
    mean_rotation_rate,
    transition_points,
)
from tugwar_ros.model.coefficients import HelixArrays, MotorCoefficients, compute_coefficients, motor_coefficients
from tugwar_ros.model.coupled import CoupledResult, coupled_velocity, helix_rates, locking_frequency
from tugwar_ros.model.design import Prescription, design_motor
from tugwar_ros.model.montecarlo import MonteCarloResult, fabricate, monte_carlo
from tugwar_ros.model.motor import Helix, Motor, validate_motor
from tugwar_ros.model.profile import MODELS, Model, Profile, velocity_profile
from tugwar_ros.model.units import PhysicalScales, brownian_covariance, gray_hancock_drag

__all__ = [
    "CoupledResult", "Helix", "HelixArrays", "MODELS", "Model", "MonteCarloResult", "Motor", "MotorCoefficients",
    "PhysicalScales", "Prescription", "Profile", "TransitionPoints", "balance_residual", "balanced_turns",
    "brownian_covariance", "compute_coefficients", "coupled_velocity", "crossover_frequency",
    "decoupled_velocity", "design_motor", "fabricate", "gray_hancock_drag", "helix_rates", "locking_frequency",
    "mean_rotation_rate", "monte_carlo", "motor_coefficients", "transition_points", "validate_motor",
    "velocity_profile",
]
