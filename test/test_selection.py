"""The selector's pure numpy pieces: windowed extremes and runs, against the plain loops."""

import math

import numpy as np
import pytest

from tugwar_ros.selection import run_around, window_extreme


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
