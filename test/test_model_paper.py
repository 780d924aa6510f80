"""The paper's numbers: Figs. 3-6 and 8, to the precision their captions and paper-notes.md give."""

import numpy as np
import pytest

from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.model import (
    coupled_velocity,
    crossover_frequency,
    decoupled_velocity,
    mean_rotation_rate,
    motor_coefficients,
    transition_points,
)

from conftest import MOTORS


def coefficients_of(*names):
    return motor_coefficients([load_motor(MOTORS / f"{name}.yaml") for name in names])


def test_fig5_transition_points_and_balance():
    coefficients = coefficients_of("fig5")
    points = transition_points(coefficients)
    np.testing.assert_allclose(points.frequencies, [5.965, 8.480], atol=1e-3)
    assert points.velocities[0] == pytest.approx(0.0, abs=2e-3)  # caption: U_1 = 0
    assert points.velocities[1] == pytest.approx(1.02, abs=0.01)  # paper-notes: ~1.02 ("~1" in caption)
    assert coefficients.propulsion_sum[0] == pytest.approx(1.7e-4, rel=0.05)  # n1 = 6.13 is rounded


def test_fig6_coefficients_transitions_and_crossover():
    coefficients = coefficients_of("fig6")
    np.testing.assert_allclose(coefficients.propulsion[0], [0.1329, -0.1710, 0.0380], atol=1e-4)
    points = transition_points(coefficients)
    np.testing.assert_allclose(points.frequencies, [3.667, 5.967, 8.371], atol=1e-3)
    np.testing.assert_allclose(points.velocities, [0.000, -0.179, 0.718], atol=1e-3)
    f0 = crossover_frequency(points)
    assert points.frequencies[1] < f0 < points.frequencies[2]
    # Eq (37) assumes sum A = 0; fig6 has sum A = 6.5e-6 (n rounded), so U(f0) is zero to ~f0 sum A
    assert decoupled_velocity(coefficients, [f0])[0, 0] == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("name", ["fig5", "fig6"])
def test_numerics_follow_the_analytic_model_away_from_transitions(name):
    """Figs. 5, 6: coupled (solid) and decoupled (dashed) agree except near the transitions."""
    coefficients = coefficients_of(name)
    points = transition_points(coefficients).frequencies
    grid = np.linspace(0.2, 3 * points[-1], 90)
    far = np.min(np.abs(grid[:, None] - points[None, :]), axis=1) > 0.25 * points[0]
    coupled = coupled_velocity(coefficients, grid[far], tolerance=5e-4).velocity[0]
    decoupled = decoupled_velocity(coefficients, grid[far])[0]
    f = grid[far]
    below, tail = f < points[0], f > 1.3 * points[-1]
    band = ~below & ~tail
    # everything synchronous: both models give f sum(A) exactly
    np.testing.assert_allclose(coupled[below], decoupled[below], atol=1e-6)
    # inside the band the coupling shifts the transitions a little (the paper's solid vs dashed)
    assert np.abs(coupled[band] - decoupled[band]).max() < 0.25 * np.abs(decoupled).max()
    # above every transition: the 1/f tails agree to a few per cent
    np.testing.assert_allclose(coupled[tail], decoupled[tail], rtol=0.08)


def test_fig5_coupled_peak_near_the_second_transition():
    coefficients = coefficients_of("fig5")
    grid = np.linspace(5.0, 10.0, 101)
    velocity = coupled_velocity(coefficients, grid, tolerance=5e-4).velocity[0]
    assert velocity.max() == pytest.approx(1.0, abs=0.1)  # caption: U_2 ~ 1 at f_2 ~ 8.5
    assert grid[np.argmax(velocity)] == pytest.approx(8.5, abs=0.3)
    assert np.abs(velocity[grid < 5.5]).max() < 2e-3  # tug-of-war: no motion below f_1


def test_fig3_family_from_right_to_left_handed_helix():
    names = [f"fig3_p{p}" for p in range(5)]
    coefficients = coefficients_of(*names)
    slopes = coefficients.propulsion_sum
    assert np.all(np.diff(slopes) < 0)  # initial slope falls from the right- to the left-handed helix
    assert slopes[0] > 0 > slopes[4]
    assert slopes[2] == pytest.approx(0.0, abs=1e-12)  # n1 = n2, equal angles: Eq (36) holds exactly
    # a grid that avoids f = 4.5 and 9 exactly: there the single helices sit a hair above their
    # step-out frequency (pitch angles are rounded), where a slip takes thousands of time units
    grid = np.linspace(0.2, 15.0, 60)
    coupled = coupled_velocity(coefficients, grid, tolerance=5e-4).velocity
    # the banded (red) profile: no motion below its first transition, motion inside its band
    first = transition_points(coefficients, 2).frequencies[0]
    assert np.abs(coupled[2, grid < 0.9 * first]).max() < 1e-6
    assert coupled[2].max() > 0.5
    # the two single helices are mirror images in chirality, with their own step-out frequencies
    for row in (0, 4):
        (critical,) = transition_points(coefficients, row).frequencies
        expected = coefficients.propulsion[row, 0] * mean_rotation_rate(grid, critical)
        np.testing.assert_allclose(coupled[row], expected, atol=5e-4)


def test_fig8_band_sequence_negative_small_positive():
    coefficients = coefficients_of("fig8")
    points = transition_points(coefficients)
    f1, f2, f3 = points.frequencies
    f0 = crossover_frequency(points)
    probe = np.array([0.5 * f1, 0.5 * (f1 + f2), f0, 0.5 * (f0 + f3), 2.0 * f3])
    coupled = coupled_velocity(coefficients, probe, tolerance=5e-4).velocity[0]
    small, negative, near_zero, positive, tail = coupled
    assert abs(small) < 0.05
    assert negative < -0.3
    assert abs(near_zero) < 0.2
    assert positive > 0.3
    assert abs(tail) < positive
