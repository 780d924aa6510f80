"""Invariants and limits: symmetry in f, the single helix (Eq 9), agreement with scipy's DOP853."""

import numpy as np
import pytest

from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.model import (
    Helix,
    Motor,
    coupled_velocity,
    decoupled_velocity,
    mean_rotation_rate,
    motor_coefficients,
    transition_points,
)
from tugwar_ros.model.reference import reference_velocity

from conftest import MOTORS


def shipped(*names):
    return [load_motor(MOTORS / f"{name}.yaml") for name in names]


@pytest.mark.parametrize("model", ["coupled", "decoupled"])
def test_reversing_the_field_reverses_every_velocity(model):
    coefficients = motor_coefficients(shipped("fig5", "fig6", "fig8"))
    f = np.array([0.7, 4.1, 6.3, 9.0, 17.5])
    both = np.concatenate([f, -f])
    if model == "coupled":
        velocity = coupled_velocity(coefficients, both, tolerance=5e-4).velocity
    else:
        velocity = decoupled_velocity(coefficients, both)
    np.testing.assert_array_equal(velocity[:, f.size:], -velocity[:, : f.size])
    assert np.all(coupled_velocity(coefficients, [0.0]).velocity == 0.0)


def test_mean_rotation_rate_is_eq_9():
    f = np.array([0.5, 1.0, 2.0, 4.0])
    np.testing.assert_allclose(mean_rotation_rate(f, 1.0), [0.5, 1.0, 2 - np.sqrt(3), 4 - np.sqrt(15)])
    np.testing.assert_allclose(mean_rotation_rate(-f, 1.0), -mean_rotation_rate(f, 1.0))


@pytest.mark.parametrize("chirality", [1, -1])
def test_single_helix_coupled_equals_closed_form(chirality):
    """N = 1: Eq (18) is Adler's equation, so the averages must match Eq (9) everywhere,
    including right at and just above the step-out frequency."""
    motor = Motor("single", (Helix(chirality, 0.6, 3.0, 4.0, radius=1.2, wire_radius=0.8),))
    coefficients = motor_coefficients([motor])
    (critical,) = transition_points(coefficients).frequencies
    f = np.concatenate([np.linspace(0.1, 3 * critical, 40), critical * np.array([0.999, 1.001, 1.01])])
    result = coupled_velocity(coefficients, f, tolerance=1e-4)
    expected = coefficients.propulsion[0, 0] * mean_rotation_rate(f, critical)
    assert result.converged.all()
    np.testing.assert_allclose(result.velocity[0], expected, atol=2e-4)
    assert np.all(result.error <= 1e-4)


def test_decoupled_model_is_a_sum_of_single_helix_profiles():
    coefficients = motor_coefficients(shipped("fig6"))
    f = np.linspace(-12, 12, 49)
    parts = coefficients.propulsion[0][:, None] * mean_rotation_rate(
        f[None, :], coefficients.critical_frequencies[0][:, None])
    np.testing.assert_allclose(decoupled_velocity(coefficients, f)[0], parts.sum(axis=0))


def test_batch_mixes_helix_counts_without_cross_talk():
    """Padding a two-helix motor next to three- and one-helix motors changes nothing."""
    alone = motor_coefficients(shipped("fig5"))
    mixed = motor_coefficients(shipped("fig6", "fig5", "fig3_p0"))
    f = np.array([3.0, 7.0, 12.0])
    np.testing.assert_allclose(coupled_velocity(mixed, f).velocity[1], coupled_velocity(alone, f).velocity[0],
                               atol=1e-12)
    assert np.all(coupled_velocity(mixed, f).rotation_rates[1, :, 2] == 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name, frequency", [("fig6", 14.25), ("fig8", 13.8), ("fig5", 28.5)])
def test_batched_average_agrees_with_dop853_reference(name, frequency):
    """Cases that need beats resolved (all helices slipping) or sit between bands."""
    coefficients = motor_coefficients(shipped(name))
    result = coupled_velocity(coefficients, [frequency], tolerance=2e-4)
    reference = reference_velocity(coefficients, 0, frequency, settle=60.0, window=240.0, rtol=1e-9)
    assert result.velocity[0, 0] == pytest.approx(reference, abs=3e-4)
    assert result.error[0, 0] <= 2e-4


def test_locking_frequency_is_where_synchronous_motion_ends():
    from tugwar_ros.model import locking_frequency

    coefficients = motor_coefficients(shipped("fig5", "fig6", "fig3_p0"))
    limit = locking_frequency(coefficients)
    np.testing.assert_allclose(limit[2], transition_points(coefficients, 2).frequencies[0])  # N = 1: Eq (28)
    slope = coefficients.propulsion_sum
    for row in range(2):
        inside, outside = coupled_velocity(coefficients, [0.99 * limit[row], 1.02 * limit[row]]).velocity[row]
        assert inside == pytest.approx(0.99 * limit[row] * slope[row], abs=2e-5)
        assert abs(outside - 1.02 * limit[row] * slope[row]) > 1e-3


def test_rotation_rates_average_to_the_velocity():
    coefficients = motor_coefficients(shipped("fig6"))
    result = coupled_velocity(coefficients, [2.0, 7.0, 11.0])
    via_rates = np.einsum("n,fn->f", coefficients.propulsion[0], result.rotation_rates[0])
    np.testing.assert_allclose(via_rates, result.velocity[0], atol=1e-12)
    np.testing.assert_allclose(result.rotation_rates[0, 0], 2.0, atol=1e-6)  # all synchronous at f = 2


@pytest.mark.parametrize("frequencies, message", [
    ([np.nan, 1.0], "frequency nan is not finite"),
    ([1.0, np.inf], "frequency inf is not finite"),
    ([[1.0, 2.0], [3.0, 4.0]], r"shape \(2, 2\); allowed: a one-dimensional array"),
    (3.0, r"shape \(\); allowed"),
])
@pytest.mark.parametrize("model", ["decoupled", "mean-field", "coupled"])
def test_frequencies_that_are_not_a_finite_list_are_one_line_for_every_model(frequencies, message, model):
    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.model import velocity_profile

    coefficients = motor_coefficients(shipped("fig5"))
    with pytest.raises(TugwarInputError, match=message):
        velocity_profile(coefficients, frequencies, model=model)
    if model == "decoupled":
        with pytest.raises(TugwarInputError, match=message):
            decoupled_velocity(coefficients, frequencies)


@pytest.mark.parametrize("scale", [1e-100, 1e-160, 1e-200, 1e-300])
def test_eq_9_holds_at_tiny_frequencies(scale):
    """Eq (9) is homogeneous in (f, f_c): no square may underflow (|f|^2 - f_c^2 did below 1e-154)."""
    f = np.array([0.5, 1.0, 2.0, 4.0, -2.0])
    np.testing.assert_allclose(mean_rotation_rate(scale * f, scale * 1.0), scale * mean_rotation_rate(f, 1.0),
                               rtol=1e-12, atol=0)
    assert mean_rotation_rate(scale, 0.0) == 0.0  # no torque: the helix does not turn at all
    assert mean_rotation_rate(scale, 1e-3) == scale  # far below its step-out: locked
