"""Motor files: every shipped one loads; every bad one is refused in one line naming the culprit."""

import math

import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.motor_file import dump_motor, load_motor

from conftest import MOTORS

GOOD_HELIX = "  - {chirality: 1, pitch_angle: 0.785398, turns: 4, magnetization: 6.0}\n"


def write(tmp_path, text, name="motor.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", sorted(MOTORS.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_motor_loads_and_round_trips(path, tmp_path):
    motor = load_motor(path)
    assert motor.name == path.stem
    assert load_motor(write(tmp_path, dump_motor(motor))) == motor


def test_optional_keys_take_their_defaults(tmp_path):
    motor = load_motor(write(tmp_path, "name: m\nhelices:\n" + GOOD_HELIX))
    assert motor.drag_ratio == 0.5
    (helix,) = motor.helices
    assert (helix.radius, helix.wire_radius, helix.drag) == (1.0, 1.0, 1.0)


@pytest.mark.parametrize("text, message", [
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 1.7, turns: 4, magnetization: 6}\n",
     "motor 'm', helix 1: pitch_angle = 1.7 is out of range; allowed: a number > 0 and < 1.5708 rad"),
    ("name: m\nhelices:\n" + GOOD_HELIX + "  - {chirality: -1, pitch_angle: 0.5, turns: 0, magnetization: 6}\n",
     "motor 'm', helix 2: turns = 0 is out of range; allowed: 0.001 .. 10000"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.7, turns: 4, magnetization: 6, radius: 1.0e-300}\n",
     "helix 1: radius = 1e-300 is out of range; allowed: 0.001 .. 1000 (in R)"),  # alpha was singular
    ("name: m\nhelices:\n  - {chirality: 0, pitch_angle: 0.5, turns: 2, magnetization: 6}\n",
     "helix 1: chirality = 0 is not allowed; allowed: +1 (right-handed) or -1 (left-handed)"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.5, magnetization: 6}\n",
     "helix 1: missing key 'turns'"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.5, turns: 2, magnetization: -1}\n",
     "magnetization = -1 is out of range; allowed: 0 .. 1e+06"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.5, turns: two, magnetization: 6}\n",
     "helix 1: turns = 'two' is not a finite number"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.5, turns: 2, magnetisation: 6}\n",
     "unknown key 'magnetisation'"),
    ("name: m\ndrag_ratio: 1.5\nhelices:\n" + GOOD_HELIX, "drag_ratio = 1.5 is out of range"),
    ("helices:\n" + GOOD_HELIX, "missing key 'name'"),
    ("name: m\n", "missing key 'helices'"),
    ("name: m\nhelices: []\n", "helices must be a non-empty list"),
    ("- 1\n- 2\n", "the motor must be a mapping with keys name, helices; got list"),
    ("", "got empty"),
    ("name: m\nhelices: [\n", "not valid YAML at line"),
    ("name: m\nhelices:\n  - {chirality: 1, pitch_angle: .nan, turns: 2, magnetization: 6}\n",
     "pitch_angle = nan is not a finite number"),
])
def test_bad_motor_files_are_refused_in_one_line(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(TugwarInputError) as error:
        load_motor(path)
    assert message in str(error.value)
    assert str(error.value).startswith(str(path))
    assert "\n" not in str(error.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(TugwarInputError, match="no such motor file"):
        load_motor(tmp_path / "absent.yaml")
    with pytest.raises(TugwarInputError, match="is a directory"):
        load_motor(tmp_path)


def test_pitch_angle_limits_are_open():
    from tugwar_ros.model import Helix, Motor

    for angle in (0.0, math.pi / 2):
        with pytest.raises(TugwarInputError, match="pitch_angle"):
            Motor("m", (Helix(1, angle, 1.0, 1.0),))


def test_device_fifo_huge_and_many_helices_are_refused(tmp_path):
    import os

    for device in ("/dev/zero", "/dev/urandom"):
        with pytest.raises(TugwarInputError, match="not a regular file"):
            load_motor(device)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(TugwarInputError, match="not a regular file"):
        load_motor(fifo)  # opened without blocking: no writer needed to get an answer
    with pytest.raises(TugwarInputError, match="100 helices; allowed: 1..64"):
        load_motor(write(tmp_path, "name: m\nhelices:\n" + GOOD_HELIX * 100))
    with pytest.raises(TugwarInputError, match="larger than 1048576 bytes"):
        load_motor(write(tmp_path, "name: m\nhelices:\n" + GOOD_HELIX * 20000))


def test_yaml12_numbers_and_duplicate_keys(tmp_path):
    motor = load_motor(write(tmp_path, "name: m\ndrag_ratio: 5e-1\nhelices:\n"
                                       "  - {chirality: 1, pitch_angle: 7.85398e-1, turns: 4, magnetization: 6e0}\n"))
    assert motor.drag_ratio == 0.5 and motor.helices[0].magnetization == 6.0
    with pytest.raises(TugwarInputError, match="duplicate key 'turns'"):
        load_motor(write(tmp_path, "name: m\nhelices:\n  - {chirality: 1, pitch_angle: 0.7, turns: 4, turns: 5, "
                                   "magnetization: 6}\n"))
