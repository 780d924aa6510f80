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
from tugwar_ros.model.motor import HELIX_RANGES, Motor, validate_motor
from tugwar_ros.model.profile import velocity_profile
from tugwar_ros.validation import Range

DESIGN_FEATURES = ("pitch_angle", "turns", "radius", "wire_radius", "magnetization")


MAX_REDRAWS = 100  # rounds of redrawing out-of-range values; even a design at a range's end fails one w.p. 1/2
MAX_ENSEMBLE_CELLS = 20_000_000  # (realizations + 1) x helices^2: the coupling matrices, 160 MB an array
# a fabrication error (3 sigma, relative): 1 would make a feature's sign a coin toss.  A lab file's
# fleet and a calibration file's fabrication block are held to it too
FABRICATION_ERROR = Range(0.0, 1.0, high_open=True)
REALIZATIONS = Range(1, integer=True)
SEED = Range(0, 2**32 - 1, integer=True)  # a lab's or a Monte Carlo's seed (numpy's legacy seeds' range)


def fabricate(motor: Motor, count: int, error: float, rng: np.random.Generator) -> HelixArrays:
    """``count`` realizations of ``motor`` with relative fabrication error ``error`` (3 sigma).

    A draw that leaves a motor's allowed range (theta outside (0, pi/2), a length below 1e-3, a
    negative magnetization: ``motor.HELIX_RANGES``) is drawn again, so the result is a truncated
    Gaussian; with error <= 0.3 that happens with probability below 1e-9 per feature away from
    the range's ends.  A feature whose design value is 0 (magnetization) stays 0.  After
    ``MAX_REDRAWS`` rounds with values still outside, one line says which.
    """
    count = REALIZATIONS.check(count, "montecarlo", "count")
    error = FABRICATION_ERROR.check(error, "montecarlo", "error")
    validate_motor(motor)
    design = HelixArrays.from_motors([motor] * int(count))
    features = {}
    for name in DESIGN_FEATURES:
        mean = getattr(design, name)
        value = mean * (1.0 + error / 3.0 * rng.standard_normal(mean.shape))
        allowed = HELIX_RANGES[name]
        bad = ~allowed.contains_all(value)  # the design itself is inside: only drawn values can be out
        for _ in range(MAX_REDRAWS):
            if not bad.any():
                break
            value[bad] = mean[bad] * (1.0 + error / 3.0 * rng.standard_normal(int(bad.sum())))
            bad = ~allowed.contains_all(value)
        else:
            if bad.any():
                helix = int(np.argwhere(bad)[0, 1]) + 1
                raise TugwarInputError(
                    f"montecarlo: motor '{motor.name}', helix {helix}: {name} = {mean[0, helix - 1]:g} with error "
                    f"{error:g} still fell outside {allowed.allowed()} after {MAX_REDRAWS} draws; allowed: a design "
                    "value farther from the range's end, or a smaller error")
        features[name] = value
    return dataclasses.replace(design, **features)


def check_ensemble_size(count: int, helices: int) -> None:
    """Refuse, before drawing, an ensemble whose (count + 1) coupling matrices of helices^2 cells
    (Eq 19; ``compute_coefficients`` holds a few arrays of that size) exceed ``MAX_ENSEMBLE_CELLS``."""
    cells = (count + 1) * helices**2
    if cells > MAX_ENSEMBLE_CELLS:
        most = max(MAX_ENSEMBLE_CELLS // helices**2 - 1, 0)
        raise TugwarInputError(
            f"montecarlo: {count} realizations (+ the design) x {helices}^2 helix pairs = {cells:.3g} coupling-matrix "
            f"cells; allowed: at most {MAX_ENSEMBLE_CELLS:.3g} (count <= {most} for a motor of {helices} helices)")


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
    converged: np.ndarray  # (count, F) the coupled averages that met the tolerance (all True for the closed forms)
    nominal_converged: np.ndarray  # (F,) the same for the design itself

    @property
    def unconverged(self) -> int:
        """Averages (the design's and the realizations') that did not meet the tolerance."""
        return int((~self.converged).sum() + (~self.nominal_converged).sum())


def monte_carlo(motor: Motor, frequencies, *, count: int, error: float, seed: int,
                model: str = "coupled", profile=velocity_profile, **solver) -> MonteCarloResult:
    """Fig. 8's experiment: ``count`` seeded realizations of ``motor`` across ``frequencies``.

    The realizations are drawn here, once, before ``profile`` (a :func:`velocity_profile`
    look-alike, e.g. :class:`tugwar_ros.sweeps.ChunkedProfile` on a cluster) solves them.
    """
    if REALIZATIONS.problem(count) is None:
        check_ensemble_size(int(count), motor.helix_count)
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
        converged=solved.converged[1:],
        nominal_converged=solved.converged[0],
    )
