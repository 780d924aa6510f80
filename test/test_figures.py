"""``tugwar figures``: the CLI (cheap Figs. 5 and 6 only), the CSV numbers, the drawing of every figure."""

import contextlib
import csv
import io

import numpy as np
import pytest

from tugwar_ros.cli.main import main
from tugwar_ros.figures import (
    COMPARISON,
    FIGURE_NUMBERS,
    FIGURES,
    FigureData,
    draw_figure,
    parse_selection,
    write_figure,
)
from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.io.paths import motor_directory
from tugwar_ros.model import (
    crossover_frequency,
    decoupled_velocity,
    monte_carlo,
    motor_coefficients,
    transition_points,
)


def read_columns(path):
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    return header, {name: np.array([float(row[k]) for row in body]) for k, name in enumerate(header)}


def read_rows(path):
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def figures_5_6(tmp_path_factory):
    """One in-process run of ``tugwar figures --only 5,6`` shared by the tests below."""
    directory = tmp_path_factory.mktemp("figures")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(["figures", "--out", str(directory), "--only", "6,5"])
    return directory, status, stdout.getvalue(), stderr.getvalue()


def test_cli_writes_the_selected_figures_and_lists_them(figures_5_6):
    directory, status, stdout, stderr = figures_5_6
    assert status == 0
    expected = [directory / name for name in ("fig5.csv", "fig5_points.csv", "fig5.png",
                                              "fig6.csv", "fig6_points.csv", "fig6.png")]
    assert stdout.splitlines() == [str(path) for path in expected]
    for path in expected:
        assert path.stat().st_size > 0
    for png in expected[2::3]:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in directory.iterdir()) == sorted(p.name for p in expected)
    assert "it/s" not in stderr and "%|" not in stderr  # no progress bar when stderr is not a terminal


def test_fig6_csv_reaches_the_captions_transition_velocities(figures_5_6):
    directory = figures_5_6[0]
    header, columns = read_columns(directory / "fig6.csv")
    assert header == ["frequency", "fig6_coupled", "fig6_decoupled"]
    frequency, decoupled, coupled = columns["frequency"], columns["fig6_decoupled"], columns["fig6_coupled"]
    assert np.all(frequency > 0) and frequency.max() <= 12.0 and np.all(np.diff(frequency) > 0)
    # caption of Fig. 6 with f2 corrected (paper-notes): U_hat ~ -0.179 at f2 ~ 5.967, 0.718 at f3 ~ 8.371
    lowest, highest = decoupled.argmin(), decoupled.argmax()
    assert decoupled[lowest] == pytest.approx(-0.179, abs=0.01)
    assert frequency[lowest] == pytest.approx(5.967, abs=0.1)
    assert decoupled[highest] == pytest.approx(0.718, abs=0.01)
    assert frequency[highest] == pytest.approx(8.371, abs=0.1)
    # balanced motor (Eq 34, to the rounding of its published parameters): at rest below f1 ~ 3.667
    assert np.abs(decoupled[frequency < 3.6]).max() < 1e-4
    assert np.abs(coupled[frequency < 3.5]).max() < 2e-3
    # the numerics follow the analytic model away from the transitions
    far = frequency > 9.5
    assert np.abs(coupled[far] - decoupled[far]).max() < 0.05

    points = read_rows(directory / "fig6_points.csv")
    transitions = [row for row in points if row["kind"] == "transition"]
    f = np.array([float(row["frequency"]) for row in transitions])
    u = np.array([float(row["velocity"]) for row in transitions])
    np.testing.assert_allclose(f, [3.667, 5.967, 8.371], atol=1e-3)
    np.testing.assert_allclose(u, [0.0, -0.179, 0.718], atol=1e-3)
    (crossover,) = [float(row["frequency"]) for row in points if row["kind"] == "crossover"]
    assert f[1] < crossover < f[2]  # Eq (37): f0 in (f2, f3)
    at_crossover = np.interp(crossover, frequency, decoupled)
    assert abs(at_crossover) < 0.02


def test_fig5_csv_band(figures_5_6):
    directory = figures_5_6[0]
    header, columns = read_columns(directory / "fig5.csv")
    assert header == ["frequency", "fig5_coupled", "fig5_decoupled"]
    decoupled = columns["fig5_decoupled"]
    # paper-notes: f ~ (5.965, 8.480), U_hat at the second transition ~ 1.02
    assert decoupled.max() == pytest.approx(1.02, abs=0.02)
    assert columns["frequency"][decoupled.argmax()] == pytest.approx(8.48, abs=0.1)


@pytest.mark.parametrize("only", ["5,9", "five", "", "5,,6", "2"])
def test_bad_only_is_one_line_and_exit_2(tmp_path, capsys, only):
    status = main(["figures", "--out", str(tmp_path / "out"), "--only", only])
    captured = capsys.readouterr()
    assert status == 2
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tugwar figures: error: --only")
    assert "allowed" in lines[0]
    assert not (tmp_path / "out").exists()


def test_out_that_is_a_file_is_one_line_and_exit_2(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["figures", "--out", str(target), "--only", "5"]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1


def test_parse_selection_orders_and_deduplicates():
    assert parse_selection(" 6, 5,5") == (5, 6)
    assert parse_selection(",".join(map(str, FIGURE_NUMBERS))) == FIGURE_NUMBERS == (3, 4, 5, 6, 7, 8)


@pytest.mark.parametrize("number", FIGURE_NUMBERS)
def test_spec_motors_exist_and_grid_avoids_exact_step_out(number):
    spec = FIGURES[number]
    motors = [load_motor(motor_directory() / f"{name}.yaml") for name in spec.motors]
    frequencies = spec.frequencies()
    assert frequencies.size == spec.frequency_count and 150 <= frequencies.size <= 300
    assert frequencies.min() > 0 and frequencies.max() <= spec.maximum_frequency
    critical = motor_coefficients(motors).critical_frequencies
    # at a step-out frequency the coupled average never converges: keep the grid off them
    assert np.abs(frequencies[:, None, None] - critical[None]).min() > 1e-3


def stand_in(number):
    """FigureData for ``number`` with the cheap decoupled model standing in for the numerics."""
    spec = FIGURES[number]
    motors = tuple(load_motor(motor_directory() / f"{name}.yaml") for name in spec.motors)
    frequencies = spec.frequencies()
    coefficients = motor_coefficients(list(motors))
    decoupled = decoupled_velocity(coefficients, frequencies)
    points = tuple(transition_points(coefficients, row) for row in range(len(motors)))
    ensemble = None
    if spec.monte_carlo is not None:
        setup = spec.monte_carlo
        ensemble = monte_carlo(motors[0], frequencies, count=setup.count, error=setup.error, seed=setup.seed,
                               model="decoupled")
    return FigureData(spec, motors, frequencies, decoupled, decoupled, np.zeros_like(decoupled), points,
                      np.array([crossover_frequency(p) for p in points]), ensemble)


@pytest.mark.parametrize("number", [3, 4, 7, 8])
def test_every_figure_draws_and_tabulates(tmp_path, number):
    data = stand_in(number)
    written = write_figure(data, tmp_path)
    names = [path.name for path in written]
    assert names[0] == f"fig{number}.csv" and names[-1] == f"fig{number}.png"
    assert (f"fig{number}_points.csv" in names) == (FIGURES[number].kind in (COMPARISON, "designs"))
    header, columns = read_columns(tmp_path / f"fig{number}.csv")
    if number == 8:
        assert header == ["frequency", "design", "mean", "spread", "wrong_way_fraction"]
        assert np.all((columns["wrong_way_fraction"] >= 0) & (columns["wrong_way_fraction"] <= 1))
    else:
        assert header[0] == "frequency" and len(header) == 1 + 2 * len(data.motors)
        assert all(name.endswith(("_coupled", "_decoupled")) for name in header[1:])
    assert (tmp_path / f"fig{number}.png").read_bytes()[:4] == b"\x89PNG"


def test_fig7_points_are_the_prescriptions(tmp_path):
    data = stand_in(7)
    draw_figure(data, tmp_path / "fig7.png")
    header, rows = data.point_table()
    assert header == ["motor", "kind", "index", "frequency", "velocity"]
    fig7a = [(f, u) for name, kind, _, f, u in rows if name == "fig7a" and kind == "transition"]
    # the reconstruction of Fig. 7(a) was designed through (4, 0), (6, 0.5), (9, 0)
    np.testing.assert_allclose(fig7a, [(4, 0), (6, 0.5), (9, 0)], atol=1e-6)
