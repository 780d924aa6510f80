"""The rules of tugwar_ros.validation: every rule, its allowed() text and the awkward values from
outside (NaN, inf, a bool, an integer beyond float range, numpy scalars)."""

import math

import numpy as np
import pytest

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.validation import (
    Choice,
    Range,
    Vector,
    is_finite_real,
    is_integer,
    is_real,
    problem_line,
    shown,
)

HUGE = 10**400  # beyond float range: float() raises OverflowError


def refused(call, *words):
    with pytest.raises(TugwarInputError) as error:
        call()
    text = str(error.value)
    assert "\n" not in text and "; allowed: " in text
    for word in words:
        assert word in text, text
    return text


def test_type_tests():
    for value in (0, -3, np.int64(2), np.uint8(1)):
        assert is_integer(value) and is_real(value)
    for value in (1.5, np.float32(0.5), np.float64(math.nan), math.inf):
        assert is_real(value) and not is_integer(value)
    for value in (True, False, np.bool_(True), "1", None, [1], 1j):
        assert not is_real(value) and not is_integer(value)
    assert is_finite_real(3) and is_finite_real(np.float64(2.0))
    for value in (math.nan, math.inf, -math.inf, HUGE, True, "1"):
        assert not is_finite_real(value)


def test_shown_and_problem_line():
    assert shown(0.5) == "0.5" and shown("a") == "'a'"
    assert shown(10**5000).startswith("<an integer of about 5001 digits")
    assert len(shown(list(range(1000)))) == 40 and shown(list(range(1000))).endswith("...")
    assert problem_line("f", "k", 2, "is out of range", "0 .. 1") == "f: k = 2 is out of range; allowed: 0 .. 1"
    assert problem_line("", "k", 2, "is bad", "x") == "k = 2 is bad; allowed: x"


@pytest.mark.parametrize("rule, text", [
    (Range(0.0, 1.0), "0 .. 1"),
    (Range(0.0, 1.0, unit="T"), "0 .. 1 T"),
    (Range(0.0, 1.0, low_open=True), "a number > 0 and <= 1"),
    (Range(0.0, 1.0, high_open=True), "a number >= 0 and < 1"),
    (Range(0.0, low_open=True, unit="K"), "a number > 0 K"),
    (Range(high=5.0), "a number <= 5"),
    (Range(), "a finite number"),
    (Range(unit="s"), "a finite number s"),
    (Range(1, integer=True), "an integer >= 1"),
    (Range(0, 2**32 - 1, integer=True), "0 .. 4294967295, whole"),
    (Range(1e-3, 1e4), "0.001 .. 10000"),
])
def test_range_allowed_text(rule, text):
    assert rule.allowed() == text


def test_range_problem_and_check():
    unit = Range(0.0, 1.0, low_open=True)
    assert unit.problem(0.5) is None and unit.problem(1) is None and unit.problem(np.float32(0.25)) is None
    assert unit.problem(0.0) == "is out of range" and unit.problem(1.0000001) == "is out of range"
    for value in (math.nan, math.inf, -math.inf, True, np.bool_(False), "0.5", None, [0.5], HUGE):
        assert unit.problem(value) == "is not a finite number", value
    assert unit.check(1, "f", "k") == 1 and isinstance(unit.check(1, "f", "k"), int)
    assert type(unit.check(np.float64(0.5), "f", "k")) is float
    refused(lambda: unit.check(2.0, "file", "key"), "file: key = 2.0 is out of range; allowed: a number > 0 and <= 1")
    refused(lambda: unit.check(HUGE, "file", "key"), "digits", "is not a finite number")
    unbounded = Range()
    assert unbounded.check(-1e300, "", "x") == -1e300
    refused(lambda: unbounded.check(math.nan, "", "x"), "x = nan is not a finite number; allowed: a finite number")


def test_integer_range():
    count = Range(1, 10, integer=True)
    assert count.check(3, "", "n") == 3 and count.check(np.int32(4), "", "n") == 4
    assert count.check(5.0, "", "n") == 5 and type(count.check(5.0, "", "n")) is int  # whole: taken
    assert count.problem(1.5) == "is not a whole number"
    assert count.problem(math.nan) == "is not an integer" and count.problem(True) == "is not an integer"
    assert count.problem("3") == "is not an integer"
    assert count.problem(0) == "is out of range" and count.problem(11) == "is out of range"
    assert count.problem(HUGE) == "is out of range" and Range(integer=True).problem(-HUGE) == "is out of range"
    refused(lambda: count.check(HUGE, "", "n"), "n = <an integer of about 401 digits>")


def test_contains_all():
    rule = Range(0.0, 1.0, high_open=True)
    values = np.array([0.0, 0.5, 1.0, -0.1, math.nan, math.inf])
    assert rule.contains_all(values).tolist() == [True, True, False, False, False, False]
    assert Range().contains_all(np.array([1e300, math.nan])).tolist() == [True, False]


def test_check_all():
    rule = Range(0.0, 10.0, low_open=True, unit="s")
    assert rule.check_all([1, 2.5, np.float64(3)], "f", "d").tolist() == [1.0, 2.5, 3.0]
    assert rule.check_all((), "f", "d").size == 0
    refused(lambda: rule.check_all([1.0, 0.0], "f", "d"), "f: d[1] = 0.0 is out of range; allowed: a number > 0")
    refused(lambda: rule.check_all([1.0, True], "f", "d"), "d[1] = True is not a finite number")
    refused(lambda: rule.check_all([1.0, math.nan], "f", "d"), "d[1] = nan is not a finite number")
    refused(lambda: rule.check_all([1.0, "2"], "f", "d"), "d[1] = '2' is not a finite number")
    refused(lambda: rule.check_all([1.0, HUGE], "f", "d"), "d[1] = <an integer of about 401 digits>")
    refused(lambda: rule.check_all("12", "f", "d"), "d = '12' is not a list of numbers")
    refused(lambda: rule.check_all([[1.0]], "f", "d"), "is not a list of numbers")
    whole = Range(0, 5, integer=True)
    refused(lambda: whole.check_all([1, 2.5], "f", "n"), "n[1] = 2.5 is not a whole number")
    big = list(np.linspace(0.1, 9.9, 1_000_000))
    assert rule.check_all(big, "f", "d").size == 1_000_000  # vectorized: well within a test's time


def test_vector():
    position = Vector(3, max_norm=1.0, unit="m")
    assert position.allowed() == "a list of 3 finite numbers (m) of norm <= 1"
    assert Vector(3, nonzero=True, unit="a direction").allowed() == "a list of 3 finite numbers (a direction), not all zero"
    assert position.check([0, 0, 1], "f", "goal").tolist() == [0.0, 0.0, 1.0]
    assert position.check(np.array([0.1, 0.2, 0.3]), "f", "goal").dtype == float
    assert position.problem([1.0, 1.0, 0.0]) == "is too long"
    for value in ([1, 2], [0, 0, math.nan], [0, 0, True], "abc", None, [0, 0, HUGE], [[0, 0, 0]]):
        assert position.problem(value) == "is not a list of 3 finite numbers", value
    assert Vector(3).problem([1e308, 1e308, 1e308]) == "is too long"  # the norm overflows
    assert Vector(3, nonzero=True).problem([0, 0, 0]) == "is zero"
    refused(lambda: position.check([2.0, 0, 0], "lab", "position"), "lab: position = [2.0, 0, 0] is too long",
            "norm <= 1")
    rows = np.array([[0, 0, 0.5], [0, 0, 2.0], [math.nan, 0, 0], [0.8, 0.8, 0]])
    assert position.contains_all(rows).tolist() == [True, False, False, False]
    assert position.contains([0.0, 0.0, 1.0]) and not position.contains([0.0, math.inf, 0.0])


def test_choice():
    chirality = Choice((1, -1), "+1 (right-handed) or -1 (left-handed)")
    assert chirality.allowed() == "+1 (right-handed) or -1 (left-handed)"
    assert chirality.check(1, "", "h") == 1 and chirality.contains(-1.0) and chirality.contains(np.int64(-1))
    for value in (0, 2, True, np.bool_(True), math.nan, "1", None, [1]):
        assert not chirality.contains(value), value
    refused(lambda: chirality.check(0, "motor 'm', helix 1", "chirality"),
            "motor 'm', helix 1: chirality = 0 is not allowed; allowed: +1 (right-handed) or -1")
    flag = Choice((True, False), "true or false")
    assert flag.contains(True) and flag.contains(np.bool_(False))
    assert not flag.contains(1) and not flag.contains(0.0) and not flag.contains("yes")
    assert Choice(("a", "b")).allowed() == "a, b"
    assert not Choice((1, 2)).contains(np.array([1, 2]))  # an array is not one value
