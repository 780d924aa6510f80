"""io/schema.py: bounded YAML reading (regular files, size, aliases, depth, duplicate keys, YAML 1.2
numbers) and the shared value checks."""

import os
import threading
import time

import numpy as np
import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import (
    MAX_DEPTH,
    MAX_NODES,
    check_keys,
    integer,
    load_yaml_text,
    number,
    read_regular_file,
    read_yaml,
    vector3,
)


def refused(call, *words):
    with pytest.raises(TugwarInputError) as error:
        call()
    message = str(error.value)
    assert "\n" not in message and len(message) < 400, message
    for word in words:
        assert word in message, message
    return message


def alias_bomb(levels: int = 9) -> str:
    letters = "abcdefghijklmnop"
    lines = [f'{letters[0]}: &{letters[0]} ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for previous, name in zip(letters, letters[1:levels + 1]):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{previous}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def test_yaml12_numbers_are_numbers():
    data = load_yaml_text("a: 1e-6\nb: 1.0e300\nc: .5\nd: -.inf\ne: 1_000\nf: 2\ng: '1e-6'\nh: 1E+3\n", "f")
    assert data == {"a": 1e-6, "b": 1e300, "c": 0.5, "d": -np.inf, "e": 1000, "f": 2, "g": "1e-6", "h": 1000.0}
    assert isinstance(data["a"], float) and isinstance(data["f"], int)


def test_alias_bomb_is_refused_quickly_and_benign_aliases_are_kept():
    start = time.process_time()
    refused(lambda: load_yaml_text(alias_bomb(), "bomb.yaml"), "bomb.yaml", f"more than {MAX_NODES} values")
    assert time.process_time() - start < 5.0  # expansion is measured, never built (9**10 values)
    assert load_yaml_text("a: &x [1, 2]\nb: *x\n", "f") == {"a": [1, 2], "b": [1, 2]}
    refused(lambda: load_yaml_text("a: &a [*a]\n", "f"), "refers to its own anchor")


def test_depth_duplicates_and_huge_integers():
    refused(lambda: load_yaml_text("[" * 5000 + "]" * 5000, "deep.yaml"), "deep.yaml", f"{MAX_DEPTH} levels")
    assert load_yaml_text("[" * 10 + "]" * 10, "f") is not None
    refused(lambda: load_yaml_text("length_scale: 1e-6\nlength_scale: 2e-6\n", "lab.yaml"),
            "lab.yaml", "line 2", "duplicate key 'length_scale'")
    refused(lambda: load_yaml_text("x: " + "9" * 5000 + "\n", "f"), "f: not valid YAML")
    refused(lambda: load_yaml_text(b"\xff\xfe", "f"), "not UTF-8")


def test_only_regular_files_of_bounded_size(tmp_path):
    refused(lambda: read_regular_file("/dev/zero", "motor file"), "/dev/zero", "not a regular file")
    refused(lambda: read_regular_file("/dev/urandom", "motor file"), "not a regular file")
    refused(lambda: read_regular_file(tmp_path, "motor file"), "is a directory")
    refused(lambda: read_regular_file(tmp_path / "absent", "motor file"), "no such motor file")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    done = threading.Event()

    def read_fifo():
        refused(lambda: read_yaml(fifo, "motor file"), "not a regular file")
        done.set()

    thread = threading.Thread(target=read_fifo, daemon=True)
    thread.start()
    thread.join(10.0)
    assert done.is_set()  # no writer ever opens the FIFO: a blocking open would hang here
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * 5000)
    refused(lambda: read_regular_file(big, "lab file", max_bytes=4096), "larger than 4096 bytes")
    assert read_regular_file(big, "lab file", max_bytes=5000) == b"#" * 5000


def test_number_integer_vector3_check_keys():
    assert number(3, "f", "k", 0.0, low_open=True) == 3 and isinstance(number(3, "f", "k"), int)
    assert number(np.float64(0.5), "f", "k", 0.0, 1.0) == 0.5
    for bad in (True, "1", None, float("nan"), float("inf"), 10**400, [1]):
        refused(lambda bad=bad: number(bad, "where", "key"), "where: key =", "not a finite number")
    refused(lambda: number(0.0, "f", "length_scale", 0.0, low_open=True), "length_scale = 0.0 is out of range",
            "allowed: a number > 0")
    refused(lambda: number(2.0, "f", "k", 0.0, 1.0), "allowed: 0 .. 1")
    refused(lambda: number(10**5000, "f", "k"), "digits")
    assert integer(7, "f", "seed", 0) == 7
    refused(lambda: integer(-1, "f", "seed", 0), "seed = -1", ">= 0")
    refused(lambda: integer(1.5, "f", "seed", 0), "seed = 1.5")
    assert vector3([0, 0, 1], "f", "axis").tolist() == [0.0, 0.0, 1.0]
    refused(lambda: vector3([1e308, 1e308, 1e308], "f", "rotation_axis"), "rotation_axis", "3 finite numbers")
    refused(lambda: vector3([0, 0, 0], "f", "axis", nonzero=True), "not all zero")
    refused(lambda: vector3([2.0, 0, 0], "f", "position", max_norm=1.0), "norm <= 1")
    refused(lambda: vector3([1, 2], "f", "goal"), "goal")
    check_keys({"a": 1}, "f", ("a", "b"))
    refused(lambda: check_keys({"c": 1}, "f", ("a", "b")), "unknown key 'c'")
    refused(lambda: check_keys({"a": 1}, "f", ("a", "b"), required=("b",)), "missing key 'b'")
