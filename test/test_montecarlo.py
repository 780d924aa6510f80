"""Fabrication-error Monte Carlo (Fig. 8 protocol): seeded, statistically sane."""

import numpy as np
import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.model import fabricate, monte_carlo
from tugwar_ros.model.montecarlo import DESIGN_FEATURES

from conftest import MOTORS

FIG8 = load_motor(MOTORS / "fig8.yaml")


def test_same_seed_same_ensemble_other_seed_other_ensemble():
    f = np.linspace(1.0, 30.0, 12)
    first = monte_carlo(FIG8, f, count=6, error=0.05, seed=11, tolerance=1e-3)
    again = monte_carlo(FIG8, f, count=6, error=0.05, seed=11, tolerance=1e-3)
    other = monte_carlo(FIG8, f, count=6, error=0.05, seed=12, tolerance=1e-3)
    np.testing.assert_array_equal(first.velocities, again.velocities)
    assert not np.allclose(first.velocities, other.velocities)
    assert first.velocities.shape == (6, 12)
    np.testing.assert_allclose(first.mean, first.velocities.mean(axis=0))
    assert np.all((0 <= first.wrong_way) & (first.wrong_way <= 1))


def test_features_spread_with_three_sigma_equal_to_the_error():
    realizations = fabricate(FIG8, 4000, 0.06, np.random.default_rng(5))
    for name in DESIGN_FEATURES:
        values = getattr(realizations, name)[:, 0]
        design = getattr(FIG8.helices[0], name)
        assert values.mean() == pytest.approx(design, rel=0.003)
        assert values.std() == pytest.approx(0.02 * design, rel=0.05)  # 3 sigma = 6 %
    assert np.all(realizations.chirality == [[1, -1, 1]])


def test_zero_error_reproduces_the_design():
    f = np.array([3.0, 12.0, 20.0])
    result = monte_carlo(FIG8, f, count=3, error=0.0, seed=1, model="decoupled")
    np.testing.assert_allclose(result.velocities, np.broadcast_to(result.nominal, (3, 3)))
    assert np.all(result.spread < 1e-12) and np.all(result.wrong_way == 0)


def test_fig8_robustness_wrong_way_only_where_the_design_is_slow():
    """Fig. 8: realizations may move the wrong way near the design's zero crossings, not in its bands."""
    f = np.array([8.0, 13.48, 20.0])  # inside the negative band, at f0, inside the positive band
    result = monte_carlo(FIG8, f, count=40, error=0.05, seed=8, tolerance=1e-3)
    negative, crossover, positive = result.wrong_way
    assert negative == 0 and positive == 0
    assert crossover > 0.1
    assert result.mean[0] < -0.3 and result.mean[2] > 0.3


@pytest.mark.parametrize("count, error, message", [(0, 0.05, "count = 0"), (5, 1.5, "error = 1.5"),
                                                   (5, -0.1, "error = -0.1")])
def test_bad_monte_carlo_arguments(count, error, message):
    with pytest.raises(TugwarInputError, match=message):
        monte_carlo(FIG8, [1.0], count=count, error=error, seed=0)
