"""The mean-field closure of Eq (18) (model/mean_field.py): its limits, its consistency, its accuracy."""

import dataclasses
import math

import numpy as np
import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.model import Helix, Motor, coupled_velocity, decoupled_velocity, motor_coefficients, velocity_profile
from tugwar_ros.model.coupled import locking_frequency
from tugwar_ros.model.mean_field import mean_field_helix_rates, mean_field_velocity, torque_feedback
from tugwar_ros.model.reference import random_family


@pytest.fixture(scope="module")
def family_motors():
    return random_family(12, np.random.default_rng(10))


@pytest.fixture(scope="module")
def family(family_motors):
    return motor_coefficients(family_motors)


def test_a_single_helix_is_eq_9_exactly():
    helices = [Helix(chirality=c, pitch_angle=p, turns=n, radius=r, magnetization=m)
               for c, p, n, r, m in ((1, 0.5, 3, 1.0, 2.0), (-1, 1.0, 8, 0.6, 9.0), (1, 0.8, 1.5, 1.8, 0.4))]
    coefficients = motor_coefficients([Motor(f"h{k}", (helix,)) for k, helix in enumerate(helices)])
    frequencies = np.linspace(-12.0, 12.0, 241)
    closure = mean_field_velocity(coefficients, frequencies)
    np.testing.assert_allclose(closure, decoupled_velocity(coefficients, frequencies), rtol=0, atol=1e-12)


def test_every_helix_turns_with_the_field_up_to_the_coupled_locking_frequency(family):
    locking = locking_frequency(family)
    below = mean_field_helix_rates(family, np.concatenate([locking * (1 - 1e-9), [0.0]]))
    above = mean_field_helix_rates(family, locking * (1 + 1e-3))
    rows = np.arange(locking.size)
    np.testing.assert_allclose(below[rows, rows], np.where(family.mask, locking[:, None] * (1 - 1e-9), 0.0),
                               rtol=0, atol=1e-12)
    assert np.all(below[:, -1] == 0)  # f = 0: nothing turns
    slipping = np.abs(above[rows, rows] - locking[:, None] * (1 + 1e-3)) > 1e-9
    assert np.all((slipping & family.mask).any(axis=1))  # just above it, some helix slips


def test_velocity_is_odd_in_frequency(family):
    frequencies = np.linspace(0.1, 8.0, 50)
    positive = mean_field_velocity(family, frequencies)
    negative = mean_field_velocity(family, -frequencies)
    np.testing.assert_array_equal(negative, -positive)


def test_the_closure_holds_at_the_solution(family):
    """U = sum_i A_i <dTheta_i/dtau>, and each helix is the Adler oscillator its drive makes it:
    slip^2 = a^2 - b^2 where it slips, |a| <= b where it is locked (module docstring)."""
    frequencies = np.linspace(0.05, 1.5, 60) * family.critical_frequencies.max()
    velocity, rates = mean_field_velocity(family, frequencies), mean_field_helix_rates(family, frequencies)
    mask = family.mask[:, None, :]
    propulsion = np.where(family.mask, family.propulsion, 0.0)[:, None, :]
    np.testing.assert_allclose(velocity, (propulsion * rates).sum(axis=-1), rtol=0, atol=1e-12)
    feedback = torque_feedback(family)[:, None, :]
    own = 1.0 - feedback * propulsion
    f = frequencies[None, :, None]
    drive = f - feedback * (velocity[..., None] - propulsion * rates) / own
    critical = np.broadcast_to(np.where(family.mask, family.isolated_gain, 0.0)[:, None, :] / own, drive.shape)
    slip = f - rates
    slipping = mask & (np.abs(slip) > 1e-12)
    assert slipping.any() and (mask & ~slipping).any()
    np.testing.assert_allclose(slip[slipping] ** 2, (drive**2 - critical**2)[slipping], rtol=1e-9, atol=1e-9)
    assert np.all(np.abs(drive[mask & ~slipping]) <= critical[mask & ~slipping] * (1 + 1e-9))


def test_is_within_a_fraction_of_a_percent_of_the_integrated_coupled_model(family_motors):
    """The random family (2-4 helices, weak ones common) against Eq (18) integrated: the closure's
    error is below 0.3 % of each motor's peak |U| rms (decoupled Eq 31: 2-5 %) and a tenth of the
    decoupled model's, motor by motor."""
    closure_error, decoupled_error = [], []
    for motor in family_motors:
        coefficients = motor_coefficients([motor])
        top = 1.5 * coefficients.critical_frequencies[coefficients.mask].max()
        grid = np.linspace(top / 30, top, 30)
        coupled = coupled_velocity(coefficients, grid, tolerance=1e-4).velocity[0]
        peak = np.abs(coupled).max()
        closure_error.append(math.sqrt(np.mean((mean_field_velocity(coefficients, grid)[0] - coupled) ** 2)) / peak)
        decoupled_error.append(math.sqrt(np.mean((decoupled_velocity(coefficients, grid)[0] - coupled) ** 2)) / peak)
    closure_error, decoupled_error = np.array(closure_error), np.array(decoupled_error)
    assert closure_error.max() < 3e-3, closure_error
    assert np.all(closure_error < 0.1 * decoupled_error), closure_error / decoupled_error


def test_is_the_velocity_profile_model_mean_field(family):
    frequencies = np.linspace(-5.0, 5.0, 21)
    profile = velocity_profile(family, frequencies, model="mean-field")
    np.testing.assert_array_equal(profile.velocity, mean_field_velocity(family, frequencies))
    assert profile.model == "mean-field" and np.all(profile.error == 0) and np.all(profile.converged)


@pytest.mark.parametrize("model", ["mean-field", "decoupled"])
def test_a_large_table_is_solved_in_chunks_with_the_same_values(family, monkeypatch, model):
    """The closed forms' work arrays are bounded by CHUNK_ELEMENTS (five 64-helix motors x 1e6
    frequencies took 7.6 GB resident in one piece); chunking does not change a value."""
    from tugwar_ros.model import analytic

    frequencies = np.linspace(-6.0, 6.0, 301)
    whole = velocity_profile(family, frequencies, model=model).velocity
    monkeypatch.setattr(analytic, "CHUNK_ELEMENTS", 7 * family.mask.size)  # 7 frequencies a solve
    np.testing.assert_array_equal(velocity_profile(family, frequencies, model=model).velocity, whole)


def test_a_coupling_too_strong_for_the_closure_is_one_clear_error(family):
    strong = dataclasses.replace(family, correction=family.correction * 40.0)
    with pytest.raises(TugwarInputError, match="mean-field model: .*allowed: below 1/3, or use the coupled model"):
        mean_field_velocity(strong, [1.0])


@pytest.mark.parametrize("scale", [1e-160, 1e-200, 1e-300])
def test_the_closure_holds_at_tiny_frequencies(family, scale):
    """The closure is homogeneous in (f, g_i): scaling both scales every rate (the squares of the
    slip's quadratic underflowed below |f| ~ 1e-154)."""
    from tugwar_ros.model.mean_field import mean_field_rates

    frequencies = np.array([0.3, 1.0, 2.5, 6.0])[None, :]
    arguments = (torque_feedback(family)[:, None], family.propulsion[:, None], family.mask[:, None])
    rates = mean_field_rates(frequencies, family.isolated_gain[:, None], *arguments)
    tiny = mean_field_rates(scale * frequencies, scale * family.isolated_gain[:, None], *arguments)
    np.testing.assert_allclose(tiny / scale, rates, rtol=1e-9, atol=1e-12)
