"""Lab files: the shipped lab, physical units, and one-line errors naming file, key, value, allowed."""

import math

import numpy as np
import pytest
import yaml

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.lab_file import load_lab
from tugwar_ros.model.units import PhysicalScales

from conftest import MOTORS, REPO


def write(tmp_path, data, name="lab.yaml"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


def good(**changes):
    data = {
        "length_scale": 1.0e-6, "characteristic_frequency": 6.2832, "reference_field": 0.005,
        "fleet": [{"name": "alpha", "motor": str(MOTORS / "fig5.yaml"), "position": [0.0, 0.0, 0.0],
                   "goal": [0.0, 0.0, 1.0e-5]}],
    }
    data.update(changes)
    return data


def test_shipped_lab_has_three_motors_with_goals_on_their_lines():
    lab = load_lab(REPO / "config" / "lab.yaml")
    assert lab.names == ["low", "mid", "high"]
    offsets = lab.goals() - lab.positions()
    along = offsets @ lab.rotation_axis
    assert np.allclose(offsets, along[:, None] * lab.rotation_axis)
    assert np.all(np.abs(along) > 1e-5)
    assert lab.characteristic_frequency_at(2 * lab.reference_field) == pytest.approx(2 * lab.characteristic_frequency)


def test_motor_paths_resolve_next_to_the_lab_and_by_shipped_name(tmp_path):
    (tmp_path / "motors").mkdir()
    (tmp_path / "motors" / "mine.yaml").write_text((MOTORS / "fig6.yaml").read_text())
    data = good()
    data["fleet"] = [{"name": "a", "motor": "motors/mine.yaml", "position": [0.0, 0.0, 0.0]},
                     {"name": "b", "motor": "fig5", "position": [1e-5, 0.0, 0.0]}]
    lab = load_lab(write(tmp_path, data))
    assert [m.motor.name for m in lab.fleet] == ["fig6", "fig5"]
    assert lab.fleet[0].goal is None and np.allclose(lab.goals()[0], lab.positions()[0])


def test_physical_units_give_omega_from_eq_15(tmp_path):
    data = good(physical={"magnetization": 100.0, "wire_radius": 1.0e-7, "viscosity": 1.0e-3}, temperature=293.0)
    del data["characteristic_frequency"]
    lab = load_lab(write(tmp_path, data))
    expected = PhysicalScales(field=0.005, magnetization=100.0, length_scale=1e-6, wire_radius=1e-7,
                              viscosity=1e-3).characteristic_frequency
    assert lab.characteristic_frequency == pytest.approx(expected)
    assert lab.temperature == 293.0 and lab.physical is not None


def refused_in_one_line(path, words):
    """Loading ``path`` fails with one line that names the file and holds every one of ``words``."""
    with pytest.raises(TugwarInputError) as error:
        load_lab(path)
    message = str(error.value)
    assert "\n" not in message and str(path) in message
    for word in words:
        assert word in message


@pytest.mark.parametrize("change, words", [
    ({"fleet": []}, ["fleet", "non-empty list"]),
    ({"length_scale": -1.0}, ["length_scale", "-1.0", "allowed: 1e-09 .. 1 m"]),
    ({"reference_field": 1e300}, ["reference_field", "allowed: 1e-06 .. 1 T"]),  # overflowed Eq 15
    ({"characteristic_frequency": 1e306}, ["characteristic_frequency", "allowed: 1e-06 .. 1e+09 rad/s"]),
    ({"physical": {"magnetization": 1e8, "wire_radius": 1e-7, "viscosity": 1e-9}, "characteristic_frequency": None,
      "reference_field": 1.0},
     ["physical: Omega (Eq 15) = ", "is out of range; allowed: 1e-06 .. 1e+09 rad/s"]),
    ({"reference_field": math.nan}, ["reference_field", "allowed"]),
    ({"colour": "red"}, ["unknown key 'colour'", "allowed:"]),
    ({"rotation_axis": [0.0, 0.0]}, ["rotation_axis", "3 finite numbers"]),
    ({"rotation_axis": [0.0, 0.0, 0.0]}, ["rotation_axis", "nonzero"]),
    ({"temperature": 300.0}, ["temperature", "physical"]),
    ({"seed": -3}, ["seed = -3 is out of range", "allowed: 0 .. 4294967295, whole"]),
    ({"physical": {"magnetization": 1.0, "wire_radius": 1e-7}}, ["exactly one of"]),
])
def test_bad_top_level_values_are_one_line(tmp_path, change, words):
    data = good(**change)
    data = {key: value for key, value in data.items() if value is not None}  # None: the key left out
    path = write(tmp_path, data)
    refused_in_one_line(path, words)


@pytest.mark.parametrize(
    "entry, words",
    [
        ({"name": "alpha", "motor": "fig5"}, ["fleet[1]", "missing key 'position'"]),
        ({"name": "9lives", "motor": "fig5", "position": [0, 0, 0]}, ["name = '9lives'", "topic name"]),
        ({"name": "a" * 201, "motor": "fig5", "position": [0, 0, 0]}, ["name = 'aaa", "...'", "at most 200 characters"]),
        ({"name": "a", "motor": "nope.yaml", "position": [0, 0, 0]}, ["motor = 'nope.yaml'", "no such file"]),
        ({"name": "a", "motor": "fig5", "position": [0, 0, "x"]}, ["position", "3 finite numbers"]),
        (
            {"name": "a", "motor": "fig5", "position": [0, 0, 0], "goal": [1e-5, 0, 0]},
            ["goal", "off the motor's swimming line"],
        ),
        (
            {"name": "a", "motor": "fig5", "position": [0, 0, 0], "fabrication_error": 1.5},
            ["fabrication_error = 1.5 is out of range", "allowed: a number >= 0 and < 1"],
        ),
        ({"name": "a", "motor": "fig5", "position": [0, 0, 0], "speed": 1}, ["unknown key 'speed'"]),
        # a motor value is data: a ~user that does not exist, a NUL byte, a name the file system refuses
        ({"name": "a", "motor": "~no_such_user_tugwar/x.yaml", "position": [0, 0, 0]}, ["no such file"]),  # as written
        ({"name": "a", "motor": "/tmp/a\0b.yaml", "position": [0, 0, 0]}, ["motor", "contains a NUL byte"]),
        ({"name": "a", "motor": "x" * 5000, "position": [0, 0, 0]}, ["motor", "too long; allowed: names of at most"]),
        ({"name": "a", "motor": "d/" + "x" * 300 + ".yaml", "position": [0, 0, 0]}, ["too long"]),
    ],
)
def test_bad_fleet_entries_are_one_line(tmp_path, entry, words):
    path = write(tmp_path, good(fleet=[entry]))
    refused_in_one_line(path, words)


def test_duplicate_names_bad_yaml_missing_file_and_bad_motor(tmp_path):
    entry = {"name": "a", "motor": "fig5", "position": [0.0, 0.0, 0.0]}
    with pytest.raises(TugwarInputError, match="used twice"):
        load_lab(write(tmp_path, good(fleet=[entry, dict(entry)])))
    with pytest.raises(TugwarInputError, match="not valid YAML at line"):
        load_lab(write(tmp_path, "fleet: [unclosed", "broken.yaml"))
    with pytest.raises(TugwarInputError, match="no such lab file"):
        load_lab(tmp_path / "missing.yaml")
    bad_motor = write(tmp_path, "name: m\nhelices:\n- {chirality: 2, pitch_angle: 0.5, turns: 1, magnetization: 1}\n",
                      "motor.yaml")
    with pytest.raises(TugwarInputError, match="chirality = 2"):
        load_lab(write(tmp_path, good(fleet=[{"name": "a", "motor": str(bad_motor), "position": [0, 0, 0]}])))


def test_numbers_as_people_write_them_and_duplicate_keys(tmp_path):
    text = (f"length_scale: 1e-6\ncharacteristic_frequency: 6.2832\nreference_field: 5e-3\n"
            f"fleet:\n  - {{name: a, motor: {MOTORS / 'fig5.yaml'}, position: [0, 0, 0], goal: [0, 0, 2e-5]}}\n")
    lab = load_lab(write(tmp_path, text))
    assert lab.length_scale == 1e-6 and lab.reference_field == 5e-3 and lab.fleet[0].goal[2] == 2e-5
    with pytest.raises(TugwarInputError, match="line 2, column 1: duplicate key 'length_scale'"):
        load_lab(write(tmp_path, text.replace("characteristic_frequency", "length_scale"), "twice.yaml"))
    # an integer where a scale is expected is that number as a float (a ROS double parameter takes no int)
    lab = load_lab(write(tmp_path, text.replace("reference_field: 5e-3", "reference_field: 1"), "one.yaml"))
    assert lab.reference_field == 1.0 and isinstance(lab.reference_field, float)


@pytest.mark.slow
def test_axis_overflow_far_positions_and_bombs_are_refused(tmp_path):
    with pytest.raises(TugwarInputError, match="rotation_axis.*3 finite numbers"):
        load_lab(write(tmp_path, good(rotation_axis=[1e308, 1e308, 1e308])))
    far = good()
    far["fleet"][0]["goal"] = [0.0, 0.0, 5.0]
    with pytest.raises(TugwarInputError, match="goal.*norm <= 1"):
        load_lab(write(tmp_path, far))
    bomb = "\n".join([f"x0: &x0 [{', '.join(['1'] * 9)}]"]
                     + [f"x{k}: &x{k} [{', '.join([f'*x{k - 1}'] * 9)}]" for k in range(1, 10)])
    with pytest.raises(TugwarInputError, match="aliases expand it"):
        load_lab(write(tmp_path, bomb + "\n", "bomb.yaml"))
    from tugwar_ros.io.lab_file import MAX_FLEET

    many = good(fleet=[{"name": f"m{k}", "motor": "fig5", "position": [0, 0, 0]} for k in range(MAX_FLEET + 1)])
    with pytest.raises(TugwarInputError, match=f"{MAX_FLEET + 1} motors; allowed: 1..{MAX_FLEET}"):
        load_lab(write(tmp_path, many))


def test_camera_block_is_optional_and_parsed_in_si_units(tmp_path):
    from tugwar_ros.model.camera import CameraSpec

    assert load_lab(write(tmp_path, good())).camera is None  # absent: the poses are the truth
    assert load_lab(write(tmp_path, good(camera=None))).camera is None
    lab = load_lab(write(tmp_path, good(camera={"frame_rate": 30, "position_noise": 2.0e-7, "latency": 0.05})))
    assert lab.camera == CameraSpec(frame_rate=30.0, position_noise=2.0e-7, latency=0.05)
    assert load_lab(write(tmp_path, good(camera={"frame_rate": 12.5}))).camera == CameraSpec(12.5, 0.0, 0.0)


def test_shipped_camera_lab_is_the_default_lab_seen_by_a_camera():
    from tugwar_ros.model.camera import CameraSpec

    default, seen = load_lab(REPO / "config" / "lab.yaml"), load_lab(REPO / "config" / "lab_camera.yaml")
    assert seen.camera == CameraSpec(frame_rate=30.0, position_noise=2.0e-7, latency=0.05)
    assert default.camera is None
    assert seen.names == default.names and seen.seed == default.seed
    assert np.array_equal(seen.positions(), default.positions()) and np.array_equal(seen.goals(), default.goals())
    assert [m.fabrication_error for m in seen.fleet] == [m.fabrication_error for m in default.fleet]
    assert [m.motor for m in seen.fleet] == [m.motor for m in default.fleet]


@pytest.mark.parametrize("camera, words", [
    ("fast", ["camera = 'fast'", "a mapping with keys frame_rate, position_noise, latency"]),
    ({"position_noise": 1e-7}, ["camera", "missing key 'frame_rate'"]),
    ({"frame_rate": 30, "exposure": 0.01}, ["camera", "unknown key 'exposure'", "allowed: frame_rate"]),
    ({"frame_rate": 0}, ["camera: frame_rate = 0", "allowed: a number > 0"]),
    ({"frame_rate": "30 fps"}, ["camera: frame_rate = '30 fps'", "allowed: a number > 0"]),
    ({"frame_rate": 5000.0}, ["camera: frame_rate = 5000.0", "allowed: a number > 0 and <= 1000 Hz"]),
    ({"frame_rate": 30, "position_noise": -1e-7}, ["position_noise = -1e-07", "is out of range; allowed: 0 .. 0.001 m"]),
    ({"frame_rate": 30, "position_noise": 0.5}, ["position_noise = 0.5", "allowed: 0 .. 0.001 m"]),
    ({"frame_rate": 30, "latency": math.inf}, ["latency = inf", "is not a finite number; allowed: 0 .. 10 s"]),
    ({"frame_rate": 30, "latency": 60}, ["latency = 60", "allowed: 0 .. 10 s"]),
    ({"frame_rate": 30, "latency": True}, ["latency = True", "is not a finite number"]),
])
def test_bad_camera_blocks_are_one_line(tmp_path, camera, words):
    path = write(tmp_path, good(camera=camera))
    refused_in_one_line(path, words)


def test_a_file_whose_name_starts_with_a_tilde_is_read_as_written(tmp_path, monkeypatch):
    """A ~name with no such user stays a literal name, as the shell leaves it: ./~m.yaml is a motor,
    and --lab '~nouser/lab.yaml' is one line (it raised RuntimeError from expanduser)."""
    from tugwar_ros.cli.main import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "~m.yaml").write_text((MOTORS / "fig5.yaml").read_text())
    data = good()
    data["fleet"] = [{"name": "a", "motor": "~m.yaml", "position": [0.0, 0.0, 0.0]}]
    lab = load_lab(write(tmp_path, data))
    assert lab.fleet[0].motor.name == "fig5"
    with pytest.raises(TugwarInputError, match="no such lab file"):
        load_lab("~no_such_user_tugwar/lab.yaml")
    assert main(["profile", "~m.yaml", "--frequencies", "1"]) == 0
