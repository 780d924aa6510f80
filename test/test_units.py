"""Physical units (Eq 15) and the fluctuation-dissipation covariance (Eq 46)."""

import math
import re

import numpy as np
import pytest
from scipy.constants import Boltzmann

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import load_motor
from tugwar_ros.model import HelixArrays, PhysicalScales, brownian_covariance, gray_hancock_drag
from tugwar_ros.model.units import to_hertz, to_nondimensional_frequency

from conftest import MOTORS

SCALES = PhysicalScales(field=5e-3, magnetization=4e5, length_scale=1e-6, wire_radius=2e-7,
                        viscosity=1e-3, perpendicular_drag=2e-3)


def test_characteristic_frequency_is_eq_15():
    volume = math.pi * (2e-7) ** 2 * 1e-6
    expected = 5e-3 * 4e5 * volume / (2e-3 * (1e-6) ** 3)
    assert SCALES.characteristic_frequency == pytest.approx(expected)
    assert SCALES.velocity_scale == pytest.approx(1e-6 * expected)


def test_step_out_frequencies_in_hertz_scale_with_the_field():
    critical = 5.965  # Fig. 5's f_1
    weak, strong = SCALES, SCALES.at_field(2 * SCALES.field)
    assert to_hertz(critical, strong.characteristic_frequency) == pytest.approx(
        2 * to_hertz(critical, weak.characteristic_frequency))
    hertz = np.array([1.0, 25.0, -3.0])
    np.testing.assert_allclose(to_hertz(to_nondimensional_frequency(hertz, 62.8), 62.8), hertz)


def test_conversions_round_trip_and_step_out_in_hertz():
    from tugwar_ros.model import motor_coefficients, transition_points

    f = np.array([0.5, 5.965, -8.48])
    np.testing.assert_allclose(SCALES.frequency(SCALES.hertz(f)), f)
    u = np.array([0.0, 1.02, -0.3])
    np.testing.assert_allclose(SCALES.velocity(SCALES.metres_per_second(u)), u)
    assert SCALES.metres_per_second(1.0) == pytest.approx(SCALES.length_scale * SCALES.characteristic_frequency)
    step_out = transition_points(motor_coefficients([load_motor(MOTORS / "fig5.yaml")])).frequencies
    hertz = SCALES.hertz(step_out)
    np.testing.assert_allclose(SCALES.at_field(3 * SCALES.field).hertz(step_out), 3 * hertz)


def test_gray_hancock_coefficients():
    perpendicular, parallel = gray_hancock_drag(1e-3, 1e-7, 4e-6)
    log = math.log(80.0)
    assert perpendicular == pytest.approx(4 * math.pi * 1e-3 / (log + 0.5))
    assert parallel == pytest.approx(2 * math.pi * 1e-3 / (log - 0.5))
    assert 0.5 < parallel / perpendicular < 0.8  # rho ~ 1/2 to 2/3, as the paper assumes
    default = PhysicalScales(field=5e-3, magnetization=4e5, length_scale=1e-6, wire_radius=2e-7)
    assert default.drag == pytest.approx(gray_hancock_drag(1e-3, 2e-7, 2 * math.pi * 1e-6)[0])


def test_brownian_covariance_is_symmetric_positive_and_scales_with_temperature():
    arrays = HelixArrays.from_motors([load_motor(MOTORS / "fig6.yaml"), load_motor(MOTORS / "fig5.yaml")])
    warm = brownian_covariance(arrays, SCALES, 300.0)
    cold = brownian_covariance(arrays, SCALES, 150.0)
    np.testing.assert_allclose(warm, 2 * cold)
    np.testing.assert_allclose(warm, np.transpose(warm, (0, 2, 1)))
    assert np.all(np.linalg.eigvalsh(warm[0]) > 0)
    assert np.all(warm[1, 3, :] == 0) and np.all(warm[1, :, 3] == 0)  # fig5's padded third helix
    # translation of a free body: of order k_B T / (c_perp L) (Sec. II E 2)
    length = 2 * math.pi * 4 * 1e-6 / math.sin(math.pi / 4)
    assert 0.01 < warm[0, 0, 0] / (2 * Boltzmann * 300 / (2e-3 * length)) < 10


def test_bad_physical_scales():
    with pytest.raises(TugwarInputError, match="field = -1"):
        PhysicalScales(field=-1, magnetization=4e5, length_scale=1e-6, wire_radius=2e-7)
    with pytest.raises(TugwarInputError, match="temperature"):
        brownian_covariance(HelixArrays.from_motors([load_motor(MOTORS / "fig5.yaml")]), SCALES, 0.0)


@pytest.mark.parametrize("setting, message", [
    (dict(pitch_angle=0.0), "pitch_angle = 0.0 is out of range; allowed: a number > 0 and < 1.5708 rad"),
    (dict(pitch_angle=-0.5), "pitch_angle = -0.5 is out of range"),
    (dict(pitch_angle=math.pi / 2), "pitch_angle = 1.57"),
    (dict(pitch_angle=math.nan), "pitch_angle = nan"),
    (dict(perpendicular_drag=-1.0), "perpendicular_drag = -1.0 is out of range; allowed: a number > 0 N s / m^2 (or None"),
    (dict(perpendicular_drag=math.nan), "perpendicular_drag = nan is not a finite number"),
    (dict(perpendicular_drag=0.0), "perpendicular_drag = 0.0 is out of range"),
    (dict(perpendicular_drag=math.inf), "perpendicular_drag = inf is not a finite number"),
])
def test_bad_pitch_angle_or_drag_is_one_line_up_front(setting, message):
    with pytest.raises(TugwarInputError, match=re.escape(message)) as error:
        PhysicalScales(field=0.01, magnetization=4e5, length_scale=1e-6, wire_radius=2e-7, **setting)
    assert "\n" not in str(error.value)


def test_a_given_drag_and_any_pitch_angle_inside_the_range_are_taken():
    scales = PhysicalScales(field=0.01, magnetization=4e5, length_scale=1e-6, wire_radius=2e-7,
                            perpendicular_drag=2e-3, pitch_angle=0.2)
    assert scales.drag == 2e-3 and math.isfinite(scales.characteristic_frequency)
