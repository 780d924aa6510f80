"""Every command checks all its outputs before any work (docs/reliability.md, limits): a path that
cannot be written, an empty path, a shipped file of the package or a file of the --params-dir is one
line naming the option and what is allowed, exit 2, and nothing is computed or started."""

from __future__ import annotations

from pathlib import Path

import pytest

from tugwar_ros.cli.main import main
from tugwar_ros.io.paths import config_directory, share_directory
from tugwar_ros.io.schema import output_file_problem

NO_FOLDER = "/proc/nope"  # a pseudo file system: root's permission bits say writable, a new file is refused


class WorkStarted(AssertionError):
    """Raised by a stand-in for the first step of real work: the check came too late."""


def refuse_work(*args, **kwargs):
    raise WorkStarted("the command started its work before checking its outputs")


def refused(capsys, argv, *needles) -> str:
    """Run ``tugwar argv``: exit 2 with one line on stderr holding 'allowed:' and every needle."""
    assert main(list(argv)) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "allowed:" in lines[0], lines
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_output_file_problem_tries_the_folder_and_leaves_nothing(tmp_path):
    assert output_file_problem(Path(NO_FOLDER) / "x.json") is not None
    assert output_file_problem(Path("/proc") / "x.json") is not None
    assert output_file_problem(tmp_path / "x.json") is None
    assert output_file_problem(tmp_path / "new" / "deeper" / "x.json") is None  # missing folders are created later
    assert list(tmp_path.iterdir()) == []  # the probe file is gone, no folder was made


@pytest.fixture
def no_lab_session(monkeypatch):
    """`tugwar lab` may not build its nodes: a refusal must come first."""
    import tugwar_ros.nodes.composition as composition

    monkeypatch.setattr(composition, "LabSession", refuse_work)


@pytest.mark.parametrize("option", ["--json", "--plot", "--save-calibration", "--record"])
def test_lab_refuses_an_output_on_a_pseudo_file_system_before_any_node(capsys, no_lab_session, option):
    suffix = {"--plot": "png", "--record": "mcap"}.get(option, "json")
    argv = ["lab", option, f"{NO_FOLDER}/x.{suffix}"]
    if option != "--record":
        argv.append("--no-record")
    refused(capsys, argv, option, "/proc")


@pytest.mark.parametrize("target", ["directory", "/dev/null"])
def test_lab_refuses_a_record_path_that_is_no_file_before_any_node(capsys, no_lab_session, tmp_path, target):
    path = str(tmp_path) if target == "directory" else target
    refused(capsys, ["lab", "--record", path], "--record")


@pytest.mark.parametrize("option", ["--lab", "--params-dir", "--calibration", "--json", "--plot",
                                    "--save-calibration", "--record"])
def test_lab_refuses_an_empty_path(capsys, no_lab_session, option):
    refused(capsys, ["lab", option, ""], f"{option} ''", "empty path")


@pytest.mark.parametrize("shipped", ["config/swimmer_simulator_params.yaml", "config/lab.yaml", "config/new.json",
                                     "launch/lab.json"])
def test_lab_refuses_an_output_onto_a_shipped_file(capsys, no_lab_session, tmp_path, shipped):
    path = share_directory() / shipped
    before = path.read_bytes() if path.is_file() else None
    params = tmp_path / "params"
    params.mkdir()
    refused(capsys, ["lab", "--no-record", "--params-dir", str(params), "--json", str(path)], "--json", "shipped")
    assert (path.read_bytes() if path.is_file() else None) == before


@pytest.mark.parametrize("name", ["recorder_params.yaml", "selector_params.yaml", "notes.txt"])
def test_lab_refuses_an_output_in_the_params_dir_read_or_not(capsys, no_lab_session, tmp_path, name):
    params = tmp_path / "params"
    params.mkdir()
    (params / "selector_params.yaml").write_text("selector:\n  ros__parameters: {}\n")
    for option in ("--json", "--save-calibration", "--record"):
        argv = ["lab", "--params-dir", str(params), option, str(params / name)]
        refused(capsys, argv if option == "--record" else argv + ["--no-record"], option, "--params-dir")
    assert sorted(path.name for path in params.iterdir()) == ["selector_params.yaml"]


def test_profile_refuses_its_outputs_before_computing(capsys, monkeypatch):
    import tugwar_ros.cli.profile as profile

    monkeypatch.setattr(profile, "motor_coefficients", refuse_work)
    refused(capsys, ["profile", "fig5", "--frequencies", "2", "--out", f"{NO_FOLDER}/x.csv"], "--out")
    refused(capsys, ["profile", "fig5", "--frequencies", "2", "--plot", f"{NO_FOLDER}/x.png"], "--plot")
    refused(capsys, ["profile", "fig5", "--frequencies", "2", "--out", ""], "--out ''")
    refused(capsys, ["profile", "fig5", "--frequencies", "2", "--out", str(config_directory() / "x.csv")], "shipped")


def test_montecarlo_and_design_refuse_their_outputs_before_computing(capsys, monkeypatch):
    import tugwar_ros.cli.design as design
    import tugwar_ros.cli.montecarlo as montecarlo

    monkeypatch.setattr(montecarlo, "monte_carlo", refuse_work)
    monkeypatch.setattr(design, "design_motor", refuse_work)
    montecarlo_argv = ["montecarlo", "fig5", "--count", "2", "--error", "0.01", "--seed", "1", "--frequencies", "2"]
    refused(capsys, montecarlo_argv + ["--out", f"{NO_FOLDER}/x.csv"], "--out")
    refused(capsys, montecarlo_argv + ["--plot", ""], "--plot ''")
    design_argv = ["design", "--frequencies", "1,2", "--velocities", "0,1", "--pitch-angle", "0.5"]
    refused(capsys, design_argv + ["--out", f"{NO_FOLDER}/m.yaml"], "--out")
    refused(capsys, design_argv + ["--out", str(config_directory() / "motors" / "fig5.yaml")], "shipped")


@pytest.mark.parametrize("out", ["", f"{NO_FOLDER}/figures", "/dev/null", "config"])
def test_figures_refuses_its_directory_before_computing(capsys, monkeypatch, tmp_path, out):
    import tugwar_ros.figures as figures

    monkeypatch.setattr(figures, "compute_figure", refuse_work)
    monkeypatch.chdir(tmp_path)  # '' must not mean "the current directory"
    out = str(config_directory()) if out == "config" else out
    refused(capsys, ["figures", "--out", out], "--out")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", ["", "/dev/null", "a file", f"{NO_FOLDER}/report"])
def test_report_refuses_its_directory_and_says_what_is_allowed(capsys, monkeypatch, tmp_path, out):
    import tugwar_ros.report as report

    monkeypatch.setattr(report, "build_report", refuse_work)
    if out == "a file":
        out = str(tmp_path / "taken")
        Path(out).write_text("kept\n")
    line = refused(capsys, ["report", str(tmp_path / "run.mcap"), "--out", out], "--out")
    assert "directory" in line.split("allowed:", 1)[1]
    if out.endswith("taken"):
        assert Path(out).read_text() == "kept\n"


def test_recover_refuses_a_shipped_output(capsys, monkeypatch, tmp_path):
    import tugwar_ros.recording.recover as recover

    monkeypatch.setattr(recover, "recover", refuse_work)
    source = tmp_path / "in.mcap"
    source.write_bytes(b"\x89MCAP0\r\n")
    refused(capsys, ["recover", str(source), str(config_directory() / "x.mcap")], "OUT", "shipped")


@pytest.mark.parametrize("option", ["--regex", "--exclude"])
def test_record_refuses_a_bad_regex_before_the_recorder_starts(capsys, monkeypatch, option):
    pytest.importorskip("rclpy")
    import tugwar_ros.nodes.recorder as recorder

    monkeypatch.setattr(recorder, "run", refuse_work)
    refused(capsys, ["record", option, "("], option, "regular expression")


def test_report_checks_its_default_directory_before_reading(capsys, monkeypatch):
    import tugwar_ros.report as report

    monkeypatch.setattr(report, "build_report", refuse_work)
    refused(capsys, ["report", "/proc/run.mcap"], "the report directory", "/proc/run_report")
