"""Inverse design (Eqs 39-43): prescriptions reproduced exactly by Eq (32), closely by Eq (18)."""

import math

import numpy as np
import pytest
import yaml

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import dump_motor, load_motor, motor_from_mapping
from tugwar_ros.model import Prescription, design_motor, motor_coefficients, transition_points
from tugwar_ros.model.design import propulsion_for
from tugwar_ros.model.verification import verify_design

PRESCRIPTIONS = [
    ((4.0, 7.0), (0.0, 0.8)),  # the transchiral tug-of-war motor of Fig. 5
    ((3.0, 5.0, 8.0), (0.0, -0.4, 0.6)),  # a reversing triple (Fig. 6 / 7b)
    ((3.0, 5.0, 6.0, 8.0, 10.0), (0.0, 0.6, 0.0, -0.6, 0.0)),  # Fig. 7(i)
    ((2.0, 6.0), (0.3, 1.0)),  # nonzero U_1: moves below f_1 with slope U_1 / f_1
]


@pytest.mark.parametrize("frequencies, velocities", PRESCRIPTIONS)
@pytest.mark.parametrize("pitch_angle", [math.pi / 4, 0.5])
def test_design_hits_its_transition_points(frequencies, velocities, pitch_angle):
    motor = design_motor(Prescription(frequencies, velocities, pitch_angle), name="d")
    reread = motor_from_mapping(yaml.safe_load(dump_motor(motor)), "round trip")
    assert reread == motor
    coefficients = motor_coefficients([reread])
    points = transition_points(coefficients)
    np.testing.assert_allclose(points.frequencies, frequencies, rtol=1e-9)
    np.testing.assert_allclose(points.velocities, velocities, atol=1e-9)
    assert coefficients.propulsion_sum[0] == pytest.approx(velocities[0] / frequencies[0], abs=1e-12)


def test_tug_of_war_design_balances_eq_34():
    propulsion = propulsion_for((3.0, 5.0, 8.0), (0.0, -0.4, 0.6))
    assert propulsion.sum() == pytest.approx(0.0, abs=1e-15)


def test_design_then_simulate_lands_near_the_prescription():
    """The coupled model shifts transitions a little; away from them the curves agree."""
    prescription = Prescription((4.0, 7.0), (0.0, 0.8), math.pi / 4)
    motor = design_motor(prescription)
    report = verify_design(motor, prescription, points=61)
    np.testing.assert_allclose(report.decoupled_at_points, prescription.velocities, atol=1e-9)
    assert report.coupled_first_transition == pytest.approx(4.0, rel=0.1)  # 3.78: coupling shifts it
    below = report.grid < report.coupled_first_transition
    assert np.abs(report.coupled_curve[below]).max() < 1e-6  # tug-of-war: no motion below it
    band = (report.grid > 4.0) & (report.grid < 7.0)
    assert report.coupled_curve[band].max() == pytest.approx(0.8, abs=0.08)  # the band's peak, U_2
    assert report.curve_deviation < 0.3
    assert "largest |coupled - prescribed|" in report.text()


@pytest.mark.parametrize("frequencies, velocities, pitch_angle, message", [
    ((5.0, 3.0), (0.0, 1.0), 0.7, "not strictly increasing at f_2 = 3"),
    ((3.0, 3.0), (0.0, 1.0), 0.7, "not strictly increasing"),
    ((0.0, 3.0), (0.0, 1.0), 0.7, "f_1 = 0.0 is out of range; allowed: a number > 0"),
    ((3.0, 5.0), (0.0,), 0.7, "2 frequencies and 1 velocities"),
    ((3.0, 5.0), (0.0, 1.0), 1.7, "pitch_angle = 1.7 is out of range"),
    ((3.0, 5.0), (0.0, 0.0), 0.7, "non-physical"),
    ((3.0,), (0.0,), 0.7, "non-physical"),
])
def test_bad_prescriptions_are_refused_with_a_reason(frequencies, velocities, pitch_angle, message):
    with pytest.raises(TugwarInputError, match=message.replace("|", r"\|")) as error:
        design_motor(Prescription(frequencies, velocities, pitch_angle))
    assert "\n" not in str(error.value)


def test_shipped_fig7_designs_keep_their_prescription():
    from conftest import MOTORS

    motor = load_motor(MOTORS / "fig7i.yaml")
    points = transition_points(motor_coefficients([motor]))
    np.testing.assert_allclose(points.frequencies, [3, 5, 6, 8, 10], rtol=1e-5)
    np.testing.assert_allclose(points.velocities, [0, 0.6, 0, -0.6, 0], atol=1e-5)


def run_design(capsys, *argv):
    from tugwar_ros.cli.main import main

    code = main(["design", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_design_takes_as_many_points_as_the_coupled_check_and_refuses_more_up_front(capsys, tmp_path):
    from tugwar_ros.cli.design import MAX_POINTS
    from tugwar_ros.model.coupled import MAX_HELICES

    assert MAX_POINTS == MAX_HELICES
    out = tmp_path / "seven.yaml"
    code, stdout, err = run_design(capsys, "--frequencies", "3,4,5,6,7,8,9", "--velocities", "0,0.3,0,-0.3,0,0.3,0",
                                   "--pitch-angle", "0.7", "--out", str(out))
    assert code == 2 and stdout == "" and err.count("\n") == 1
    assert "7 transition points; allowed: 1..6" in err and "--model" not in err
    assert not out.exists()


def test_design_writes_its_file_only_after_the_check(capsys, tmp_path, monkeypatch):
    from tugwar_ros.cli import design

    def failing_check(motor, prescription):
        raise TugwarInputError("verification failed")

    monkeypatch.setattr(design, "verify_design", failing_check)
    out = tmp_path / "d.yaml"
    code, _, err = run_design(capsys, "--frequencies", "4,7", "--velocities", "0,0.8", "--pitch-angle", "0.7",
                              "--out", str(out))
    assert code == 2 and "verification failed" in err
    assert not out.exists()


@pytest.mark.parametrize("frequencies, message", [
    ((1e-300, 2e-300), "f_1 = 1e-300 and f_2 = 2e-300 are too small, too large or too close together"),
    ((1e-200, 1.0000001e-200), "are too small, too large or too close together"),
    ((1e-160, 2e-160), "too small or too close together for the velocities"),  # the helices overflow
    ((5.0, 1e300), "f_1 = 5 and f_2 = 1e\\+300 are too small, too large .* = inf in doubles"),  # it overflowed
])
def test_tiny_huge_or_crowded_frequencies_are_one_line_without_a_warning(frequencies, message):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TugwarInputError, match=message) as error:
            design_motor(Prescription(frequencies, (0.0, 1.0), 0.7))
    assert "\n" not in str(error.value)


def test_tiny_frequencies_cli_prints_one_line(capsys):
    code, out, err = run_design(capsys, "--frequencies", "1e-300,2e-300", "--velocities", "0,1", "--pitch-angle", "0.7")
    assert code == 2 and out == "" and err.count("\n") == 1 and "too small, too large or too close" in err
