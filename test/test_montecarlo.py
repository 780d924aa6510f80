"""Fabrication-error Monte Carlo (Fig. 8 protocol): seeded, statistically sane."""

import contextlib
import signal

import numpy as np
import pytest

from tugwar_ros.cli.main import main
from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import dump_motor, load_motor
from tugwar_ros.model import Helix, Motor, fabricate, monte_carlo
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


# --- a helix without magnetization, redraws, the ensemble's size, unconverged averages ---------

M0 = Motor("m0", (Helix(1, 0.785398, 1.0, 6.0), Helix(-1, 0.785398, 1.0, 0.0)))


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (not hang) when the block runs longer than ``seconds``."""
    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("error", [0.0, 0.05])
def test_a_helix_without_magnetization_stays_unmagnetized_and_the_draw_ends(error):
    with deadline(20):
        realizations = fabricate(M0, 50, error, np.random.default_rng(3))
        result = monte_carlo(M0, [1.0, 20.0], count=5, error=error, seed=1, model="decoupled")
    assert np.all(realizations.magnetization[:, 1] == 0.0)
    assert np.all(realizations.magnetization[:, 0] > 0) and (error == 0) == np.all(realizations.turns == 1.0)
    assert np.all(np.isfinite(result.velocities))


def test_a_fleet_fabricates_a_motor_with_an_unmagnetized_helix():
    from tugwar_ros.model.fleet import Fleet

    with deadline(20):
        fleet = Fleet([M0], np.zeros((1, 3)), axis=[1.0, 0.0, 0.0], length_scale=1e-4, omega_per_tesla=100.0,
                      fabrication_errors=[0.02], seed=4)
    (motor,) = fleet.realized_motors
    assert motor.helices[1].magnetization == 0.0 and motor.helices[0].magnetization != 6.0


def test_every_realization_is_a_motor_the_files_allow():
    """A design at the edge of a motor's range (turns = 1e4) is fabricated inside it, not beyond."""
    edge = Motor("edge", (Helix(1, 0.6, 1e4, 1.0), Helix(-1, 0.7, 1e-3, 2.0, radius=1e3)))
    realizations = fabricate(edge, 200, 0.3, np.random.default_rng(6))
    assert np.all(realizations.turns[:, 0] <= 1e4) and np.all(realizations.turns[:, 1] >= 1e-3)
    assert np.all(realizations.radius[:, 1] <= 1e3)
    assert realizations.turns[:, 0].std() > 0  # still a spread, the truncated Gaussian's
    for row in range(200):
        realizations.motor(row, f"edge-{row}")  # validates


class AlwaysLow:
    """A generator whose every normal draw is -4 sigma: every realization falls below zero."""

    def standard_normal(self, shape):
        return np.full(shape, -4.0)


def test_redraws_are_capped_with_one_line():
    with deadline(20), pytest.raises(TugwarInputError, match=r"helix 1: pitch_angle = .* after 100 draws") as error:
        fabricate(M0, 3, 0.9, AlwaysLow())
    assert "\n" not in str(error.value)


def test_an_ensemble_beyond_the_memory_bound_is_refused_before_drawing(monkeypatch):
    from tugwar_ros.model import montecarlo

    def allocate(*args, **kwargs):
        raise AssertionError("the ensemble was drawn")

    monkeypatch.setattr(montecarlo, "fabricate", allocate)
    monkeypatch.setattr(montecarlo, "compute_coefficients", allocate)
    wide = Motor("wide", tuple(Helix(1 - 2 * (k % 2), 0.7, 1.0, 1.0 + k) for k in range(64)))
    with pytest.raises(TugwarInputError, match=r"100000 realizations .* 64\^2 helix pairs .*count <= 4881") as error:
        monte_carlo(wide, [1.0], count=100_000, error=0.05, seed=1, model="decoupled")
    assert "\n" not in str(error.value)


def test_the_ensemble_bound_cli_is_one_line(capsys, tmp_path):
    wide = Motor("wide", tuple(Helix(1 - 2 * (k % 2), 0.7, 1.0, 1.0 + k) for k in range(64)))
    path = tmp_path / "wide.yaml"
    path.write_text(dump_motor(wide))
    code = main(["montecarlo", str(path), "--count", "100000", "--error", "0.05", "--seed", "1",
                 "--frequencies", "1", "--model", "decoupled"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == "" and captured.err.count("\n") == 1
    assert "coupling-matrix cells; allowed: at most 2e+07" in captured.err


def test_the_cli_fabricates_a_helix_without_magnetization(capsys, tmp_path):
    path = tmp_path / "m0.yaml"
    path.write_text(dump_motor(M0))
    with deadline(30):
        code = main(["montecarlo", str(path), "--count", "1", "--error", "0.05", "--seed", "1",
                     "--frequencies", "1", "--model", "decoupled"])
    captured = capsys.readouterr()
    assert code == 0 and captured.out.startswith("frequency,design,mean")


def test_unconverged_averages_are_carried_and_warned_about(capsys):
    result = monte_carlo(FIG8, [13.48, 20.0], count=2, error=0.05, seed=1, tolerance=1e-9, max_steps=3000)
    assert result.converged.shape == (2, 2) and result.nominal_converged.shape == (2,)
    assert result.unconverged == int((~result.converged).sum() + (~result.nominal_converged).sum()) > 0
    assert monte_carlo(FIG8, [1.0], count=2, error=0.05, seed=1, model="decoupled").unconverged == 0
    code = main(["montecarlo", "fig8", "--count", "1", "--error", "0.05", "--seed", "1", "--frequencies", "13.48",
                 "--tolerance", "1e-12"])
    err = capsys.readouterr().err
    assert code == 0
    assert "tugwar montecarlo: warning: 2 averages did not converge (f = 13.48)" in err


def test_a_large_ensemble_is_drawn_as_its_first_curves_and_the_envelope_of_all(tmp_path, monkeypatch):
    """`montecarlo --plot` with 100,000 realizations drew 100,000 lines (minutes, 1.6 GB): now at
    most MAX_DRAWN_REALIZATIONS curves, in one collection, and the envelope of the whole ensemble."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from tugwar_ros import plotting

    figures = []
    monkeypatch.setattr(plotting, "save", lambda figure, path: figures.append(figure) or path)
    frequencies = np.linspace(0.0, 10.0, 40)
    velocities = np.random.default_rng(7).normal(size=(5000, 40))
    for count in (5000, 20):
        plotting.plot_ensemble(tmp_path / "ensemble.png", frequencies, velocities[:count], velocities.mean(axis=0))
    try:
        for figure, count in zip(figures, (5000, 20)):
            axes = figure.axes[0]
            (curves,) = [item for item in axes.collections if isinstance(item, LineCollection)]
            labels = axes.get_legend_handles_labels()[1]
            assert len(curves.get_paths()) == min(count, plotting.MAX_DRAWN_REALIZATIONS)
            if count > plotting.MAX_DRAWN_REALIZATIONS:
                assert "1000 of 5000 realizations" in labels and "envelope of all" in labels
            else:
                assert "20 realizations" in labels and "envelope of all" not in labels
        np.testing.assert_array_equal(curves.get_paths()[3].vertices[:, 1], velocities[3])
    finally:
        for figure in figures:
            plt.close(figure)
