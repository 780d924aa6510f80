"""The `tugwar` command: outputs, and one clean line with exit 2 for every bad input."""

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tugwar_ros.cli.main import main
from tugwar_ros.io.motor_file import motor_from_mapping

from conftest import MOTORS

TUGWAR = str(Path(sys.executable).parent / "tugwar")


def run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_profile_csv_has_a_column_per_motor(capsys):
    code, out, _ = run(capsys, "profile", str(MOTORS / "fig5.yaml"), "fig6", "--range", "0", "12", "7")
    assert code == 0
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0] == ["frequency", "fig5", "fig6"]
    assert len(rows) == 8
    assert float(rows[1][1]) == 0.0  # f = 0


def test_profile_json_with_critical_frequencies_and_symmetry(capsys, tmp_path):
    plot = tmp_path / "profile.png"
    code, out, _ = run(capsys, "profile", "fig6", "--frequencies", "7.5,-7.5,2", "--format", "json",
                       "--model", "decoupled", "--plot", str(plot))
    assert code == 0
    data = json.loads(out)
    assert data["frequencies"] == [7.5, -7.5, 2.0]
    fig6 = data["motors"]["fig6"]
    np.testing.assert_allclose(fig6["critical_frequencies"], [3.667, 5.967, 8.371], atol=1e-3)
    assert fig6["velocity"][1] == -fig6["velocity"][0]
    assert plot.stat().st_size > 10_000


def test_profile_json_names_the_unconverged_cases_and_writes_the_rest(capsys, tmp_path):
    """The table is written whole with the unconverged cases named (a tolerance of 1e-9 leaves
    fig5 near its second step-out unconverged, not f = 2, where every helix is synchronous), and
    an infinite estimate is JSON's null instead of the whole table refused."""
    from tugwar_ros.cli.profile import finite_or_null

    out = tmp_path / "profile.json"
    assert main(["profile", "fig5", "--frequencies", "2,8.47", "--tolerance", "1e-9", "--format", "json",
                 "--out", str(out)]) == 0
    assert "did not converge (f = 8.47)" in capsys.readouterr().err
    data = json.loads(out.read_text())
    assert data["unconverged"] == [{"motor": "fig5", "frequency": 8.47}]
    assert data["motors"]["fig5"]["error"][0] == 0.0 and np.isfinite(data["motors"]["fig5"]["velocity"]).all()
    assert finite_or_null(np.array([1e-5, np.inf, np.nan])) == [1e-5, None, None]


def test_profile_mean_field_is_close_to_the_integration(capsys):
    """`--model mean-field` (docs/model.md): the closed form, much closer to Eq (18) than Eq (31)."""
    argv = ["profile", "fig6", "--frequencies", "4,6.5,9,12", "--format", "json"]
    velocity = {model: np.array(json.loads(run(capsys, *argv, "--model", model)[1])["motors"]["fig6"]["velocity"])
                for model in ("coupled", "decoupled", "mean-field")}
    closure_error = np.abs(velocity["mean-field"] - velocity["coupled"]).max()
    assert closure_error < 0.1 * np.abs(velocity["decoupled"] - velocity["coupled"]).max()
    assert closure_error < 5e-3 * np.abs(velocity["coupled"]).max()


def test_design_writes_a_motor_and_verifies_it(capsys, tmp_path):
    out_file = tmp_path / "m.yaml"
    code, out, err = run(capsys, "design", "--frequencies", "3,5,8", "--velocities", "0,-0.4,0.6",
                         "--pitch-angle", "0.7854", "--name", "rev", "--out", str(out_file))
    assert code == 0 and out == ""
    motor = motor_from_mapping(yaml.safe_load(out_file.read_text()), "m.yaml")
    assert motor.name == "rev" and motor.helix_count == 3
    assert "verification" in err and "largest |coupled - prescribed|" in err
    code, out, _ = run(capsys, "design", "--frequencies", "3,5", "--velocities", "0,0.5", "--pitch-angle", "0.6")
    assert code == 0 and yaml.safe_load(out)["name"] == "design"


def test_montecarlo_is_reproducible(capsys):
    argv = ["montecarlo", "fig8", "--count", "4", "--error", "0.05", "--seed", "3", "--range", "2", "20", "4",
            "--model", "decoupled"]
    first, second = run(capsys, *argv)[1], run(capsys, *argv)[1]
    assert first == second
    assert first.splitlines()[0] == "frequency,design,mean,spread,wrong_way_fraction"


@pytest.mark.parametrize("argv, message", [
    (["profile", "no_such_motor.yaml", "--range", "0", "1", "3"], "no_such_motor.yaml: no such motor file"),
    (["profile", "fig5", "--range", "0", "1", "zero"], "COUNT = 'zero' must be an integer"),
    (["profile", "fig5", "--range", "0", "1", "0"], "COUNT = 0 is out of range"),
    (["profile", "fig5", "fig5", "--range", "0", "1", "3"], "distinct motor names"),
    (["profile", "fig5", "--range", "0", "1", "3", "--tolerance", "-1"], "--tolerance = -1.0 is out of range"),
    (["profile", "x" * 300, "--range", "0", "1", "3"], "too long; allowed: names of at most 255 bytes"),
    (["profile", "~no_such_user_tugwar/m.yaml", "--range", "0", "1", "3"], "no such motor file"),  # as written
    (["design", "--frequencies", "5,3", "--velocities", "0,1", "--pitch-angle", "0.7"], "not strictly increasing"),
    (["design", "--frequencies", "3,5", "--velocities", "0,0", "--pitch-angle", "0.7"], "non-physical"),
    (["design", "--frequencies", "3,5", "--velocities", "0,1", "--pitch-angle", "1.7"], "pitch_angle = 1.7"),
    (["design", "--frequencies", "3,5", "--velocities", "0,1", "--pitch-angle", "0.7", "--name", "x" * 201],
     "--name: name = 'xxx"),  # a motor file it writes must be one it reads
    (["montecarlo", "fig8", "--count", "0", "--error", "0.05", "--seed", "1", "--range", "1", "2", "2"],
     "count = 0"),
    # each model's cap on velocities one command computes (docs/reliability.md), refused before any is
    (["profile", "fig5", "fig6", "--model", "mean-field", "--range", "0", "10", "600000"],
     "2 motors x 600000 frequencies = 1.2e+06 velocities with the mean-field model; allowed: at most 1000000"),
    (["profile", "fig5", "--model", "coupled", "--range", "0", "10", "100001"],
     "velocities with the coupled model; allowed: at most 100000"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and err.startswith("tugwar ")


@pytest.mark.parametrize("command", [["profile", "fig5"], ["montecarlo", "fig8", "--count", "3", "--error", "0.05", "--seed", "1"]])
def test_an_output_that_cannot_be_written_leaves_the_others_as_they_were(capsys, tmp_path, command):
    """A plot path inside a regular file is refused before any work; one the check cannot see is bad
    (/proc takes no new files, even from root) fails before the table's file is touched."""
    table = tmp_path / "table.csv"
    table.write_text("precious\n")
    (tmp_path / "plain").write_text("a file, not a folder\n")
    grid = ["--range", "1", "5", "3", "--model", "decoupled"]
    code, out, err = run(capsys, *command, *grid, "--out", str(table), "--plot", str(tmp_path / "plain" / "x.png"))
    assert code == 2 and "--plot" in err and "not a writable directory" in err and out == ""
    if Path("/proc/self").is_dir():
        code, out, err = run(capsys, *command, *grid, "--out", str(table), "--plot", "/proc/x.png")
        assert code == 2 and "/proc/x.png" in err and out == ""
    assert table.read_text() == "precious\n"


@pytest.mark.parametrize("argv", [
    ["profile", "fig5"],  # no frequency grid
    ["profile", "fig5", "--frequencies", "1,x"],
    ["design", "--frequencies", "1,2", "--velocities", "0,1"],  # no pitch angle
    ["profile", "fig5", "--frequencies", "1", "--model", "exact"],
])
def test_usage_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.subprocess
def test_bad_motor_file_from_the_shell_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 1.7, turns: 4, magnetization: 6}\n")
    result = subprocess.run([TUGWAR, "profile", str(bad), "--range", "0", "1", "2"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip() == (f"tugwar profile: error: {bad}: motor 'm', helix 1: pitch_angle = 1.7 is out "
                                     "of range; allowed: a number > 0 and < 1.5708 rad")
