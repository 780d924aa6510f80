"""Velocity-frequency profiles: the one entry point that picks the model (coupled, decoupled, mean-field)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.analytic import checked_frequencies, decoupled_velocity
from tugwar_ros.model.coefficients import MotorCoefficients
from tugwar_ros.model.coupled import check_coupled_input, coupled_velocity
from tugwar_ros.model.mean_field import check_closure, mean_field_velocity


class Model(StrEnum):
    """The velocity models: Eq (18) integrated, Eq (31), or the closed-form closure of Eq (18)."""

    COUPLED = "coupled"
    DECOUPLED = "decoupled"
    MEAN_FIELD = "mean-field"


MODELS = tuple(model.value for model in Model)
# the closed forms: no error estimate, no solver
CLOSED_FORMS = {Model.DECOUPLED: decoupled_velocity, Model.MEAN_FIELD: mean_field_velocity}


@dataclass(frozen=True)
class Profile:
    """<U_hat>(f) for a batch of motors, shape (motors, frequencies)."""

    frequencies: np.ndarray
    velocity: np.ndarray
    error: np.ndarray  # estimated absolute error of the coupled integration; zero for the closed forms
    converged: np.ndarray
    model: str


def velocity_profile(coefficients: MotorCoefficients, frequencies, *, model: str = "coupled",
                     **solver) -> Profile:
    """Nondimensional mean velocity of every motor at every frequency: Eq (18) integrated (``coupled``),
    Eq (31) (``decoupled``) or the closed-form closure of Eq (18) (``mean-field``, :mod:`.mean_field`)."""
    frequencies = np.asarray(frequencies, dtype=float)
    if model == "coupled":
        result = coupled_velocity(coefficients, frequencies, **solver)
        return Profile(frequencies, result.velocity, result.error, result.converged, model)
    if model in CLOSED_FORMS:
        velocity = CLOSED_FORMS[model](coefficients, frequencies)
        return Profile(frequencies, velocity, np.zeros_like(velocity), np.ones(velocity.shape, bool), model)
    raise TugwarInputError(f"model = {model!r} is unknown; allowed: {', '.join(MODELS)}")


def check_profile_input(coefficients: MotorCoefficients, frequencies, *, model: str = "coupled", **solver) -> None:
    """What :func:`velocity_profile` refuses before it solves anything, at once (one line each): an
    unknown model, frequencies that are not a finite 1-D array, a motor the model does not take (the
    coupled model's helix count, the mean-field closure's coupling) and solver settings out of range.
    A sweep runs this before it starts a cluster or cuts chunks."""
    if model not in MODELS:
        raise TugwarInputError(f"model = {model!r} is unknown; allowed: {', '.join(MODELS)}")
    checked_frequencies(frequencies)
    if model == "coupled":
        check_coupled_input(coefficients, **solver)
    elif model == "mean-field":
        check_closure(coefficients)
