"""Fabrication-error Monte Carlo, the protocol of the paper's Fig. 8 (Sec. II E 3).

K realizations of one design; every design feature {theta, n, R_hat, r_hat, M_hat} of every helix
is drawn from a Gaussian with mean the designed value and 3 sigma = error x value.  Chirality is
not a continuous feature and stays as designed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model.coefficients import HelixArrays, compute_coefficients
from tugwar_ros.model.motor import Motor, validate_motor
from tugwar_ros.model.profile import velocity_profile

DESIGN_FEATURES = ("pitch_angle", "turns", "radius", "wire_radius", "magnetization")


def fabricate(motor: Motor, count: int, error: float, rng: np.random.Generator) -> HelixArrays:
    """``count`` realizations of ``motor`` with relative fabrication error ``error`` (3 sigma).

    A draw that leaves the physical range (theta outside (0, pi/2), a negative length) is drawn
    again, so the result is a truncated Gaussian; with error <= 0.3 that happens with
    probability below 1e-9 per feature.
    """
    if not isinstance(count, int) or count < 1:
        raise TugwarInputError(f"montecarlo: count = {count!r} is out of range; allowed: an integer >= 1")
    if not (np.isfinite(error) and 0.0 <= error < 1.0):
        raise TugwarInputError(f"montecarlo: error = {error!r} is out of range; allowed: 0 <= error < 1")
    validate_motor(motor)
    design = HelixArrays.from_motors([motor] * count)
    features = {}
    for name in DESIGN_FEATURES:
        mean = getattr(design, name)
        value = mean * (1.0 + error / 3.0 * rng.standard_normal(mean.shape))
        upper = np.pi / 2 if name == "pitch_angle" else np.inf
        bad = (value <= 0) | (value >= upper)
        while bad.any():
            value[bad] = mean[bad] * (1.0 + error / 3.0 * rng.standard_normal(int(bad.sum())))
            bad = (value <= 0) | (value >= upper)
        features[name] = value
    return dataclasses.replace(design, **features)


@dataclass(frozen=True)
class MonteCarloResult:
    """Per frequency: every realization's velocity and the ensemble statistics."""

    frequencies: np.ndarray
    velocities: np.ndarray  # (count, F)
    nominal: np.ndarray  # (F,) the design itself
    mean: np.ndarray
    spread: np.ndarray  # standard deviation over realizations
    wrong_way: np.ndarray  # fraction of realizations moving against the design's direction
    errors: np.ndarray  # (count, F) integration error estimates (0 for the decoupled model)


def monte_carlo(motor: Motor, frequencies, *, count: int, error: float, seed: int,
                model: str = "coupled", profile=velocity_profile, **solver) -> MonteCarloResult:
    """Fig. 8's experiment: ``count`` seeded realizations of ``motor`` across ``frequencies``.

    The realizations are drawn here, once, before ``profile`` (a :func:`velocity_profile`
    look-alike, e.g. :class:`tugwar_ros.sweeps.ChunkedProfile` on a cluster) solves them.
    """
    rng = np.random.default_rng(seed)
    realizations = fabricate(motor, count, error, rng)
    everyone = dataclasses.replace(
        realizations,
        **{name: np.vstack([getattr(HelixArrays.from_motors([motor]), name), getattr(realizations, name)])
           for name in ("chirality",) + DESIGN_FEATURES + ("drag", "mask")},
        drag_ratio=np.concatenate([[motor.drag_ratio], realizations.drag_ratio]),
    )
    solved = profile(compute_coefficients(everyone), frequencies, model=model, **solver)
    nominal, velocities = solved.velocity[0], solved.velocity[1:]
    return MonteCarloResult(
        frequencies=solved.frequencies,
        velocities=velocities,
        nominal=nominal,
        mean=velocities.mean(axis=0),
        spread=velocities.std(axis=0),
        wrong_way=(velocities * nominal < 0).mean(axis=0),
        errors=solved.error[1:],
    )
