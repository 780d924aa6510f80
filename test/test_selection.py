"""The planner's pure numpy table pieces: windowed extremes, runs, selectivity, the size guard."""

import math

import numpy as np
import pytest

from tugwar_ros.control.tables import check_table_size, run_around, selectivity_of, window_extreme
from tugwar_ros.errors import TugwarInputError


@pytest.mark.parametrize("extreme, reduce", [(np.minimum, np.min), (np.maximum, np.max)])
def test_window_extreme_matches_a_loop_over_windows(extreme, reduce):
    rng = np.random.default_rng(0)
    values = rng.standard_normal((3, 301))
    frequencies = np.linspace(-15, 15, 301)
    half = np.ceil(0.05 * np.abs(frequencies) / 0.1).astype(int)  # windows of every width 1..17
    index = np.arange(301)
    low, high = np.maximum(index - half, 0), np.minimum(index + half, 300)
    expected = np.stack([reduce(values[:, a:b + 1], axis=1) for a, b in zip(low, high)], axis=1)
    np.testing.assert_array_equal(window_extreme(values, low, high, extreme), expected)


def test_run_around_is_the_contiguous_run_containing_the_index():
    mask = np.array([0, 1, 1, 1, 0, 1, 1, 0], dtype=bool)
    assert run_around(mask, 2).tolist() == [0, 1, 1, 1, 0, 0, 0, 0]
    assert run_around(mask, 6).tolist() == [0, 0, 0, 0, 0, 1, 1, 0]
    assert not run_around(mask, 0).any()
    assert run_around(np.ones(5, dtype=bool), 4).all()
    assert math.isclose(run_around(mask, 5).sum(), 2)


def test_selectivity_matches_the_loop_over_the_others():
    velocity = np.random.default_rng(1).standard_normal((6, 40))
    magnitude = np.abs(velocity)
    others = np.stack([np.delete(magnitude, row, axis=0).max(axis=0) for row in range(6)])
    np.testing.assert_allclose(selectivity_of(velocity), magnitude / others)


def test_a_table_that_does_not_fit_is_refused_before_allocating():
    check_table_size(15.0, 0.02, 8)  # the default: 750 points
    with pytest.raises(TugwarInputError, match=r"max_frequency 1000 Hz / frequency_resolution 0.0001 Hz.*allowed"):
        check_table_size(1000.0, 1e-4, 3)
    with pytest.raises(TugwarInputError, match="allowed"):
        check_table_size(15.0, 0.002, 1000)  # fine per sense, too many entries for 1000 motors
