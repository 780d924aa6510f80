"""One home for the rules a value from outside must satisfy, and for the one line that says why not.

ROS-free and file-free, so the model, the planner, the file readers and the nodes all check with
the same code and say the same words:

* :func:`is_integer`, :func:`is_real`, :func:`is_finite_real`: type tests (a bool is not a number:
  ``True`` would pass as 1; a numpy integer or float is one);
* :class:`Range`: an allowed interval, closed or open at either end, of reals or of whole numbers,
  with :meth:`Range.allowed` (what is allowed, in words), :meth:`Range.problem` (why a value is
  not, or None) and :meth:`Range.check` (the value, or one :class:`TugwarInputError` line);
* :func:`shown`: a value from a file or a message as a short repr (a 5000-digit integer or a huge
  list stays one short line);
* :func:`problem_line`: the one format every refusal uses, ``where: key = value <why>; allowed: <what>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tugwar_ros.errors import TugwarInputError


def is_integer(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_real(value) -> bool:
    """A Python or numpy int or float, not a bool; NaN and inf too."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def is_finite_real(value) -> bool:
    """A real number (:func:`is_real`) that converts to a finite float (a huge int does not)."""
    if not is_real(value):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an int beyond float range
        return False


def shown(value, limit: int = 40) -> str:
    """repr of a value from outside, cut to ``limit`` characters (repr of a 5000-digit int would fail)."""
    if isinstance(value, int) and abs(value) >= 10**30:
        text = f"<an integer of about {int(abs(value).bit_length() * 0.30103) + 1} digits>"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def problem_line(where: str, key: str, value, why: str, allowed: str) -> str:
    """The one refusal format: ``where: key = value why; allowed: allowed`` (``where`` may be empty)."""
    prefix = f"{where}: " if where else ""
    return f"{prefix}{key} = {shown(value)} {why}; allowed: {allowed}"


@dataclass(frozen=True)
class Range:
    """An allowed interval: ``low``/``high`` (None: unbounded), each end closed unless ``*_open``,
    of whole numbers if ``integer``; ``unit`` is said after the numbers (SI, for the docs)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    unit: str = ""

    def allowed(self) -> str:
        """In words: ``0.1 .. 1000`` for a closed interval, ``a number > 0 and <= 1`` otherwise."""
        kind = "an integer" if self.integer else "a number"
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and self.high is not None and not (self.low_open or self.high_open):
            return f"{self.low:g} .. {self.high:g}{unit}{', whole' if self.integer else ''}"
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        if not parts:
            return f"a finite {kind.split()[-1]}{unit}"
        return f"{kind} {' and '.join(parts)}{unit}"

    def contains(self, value: float) -> bool:
        """Whether a finite float lies inside (no type test: see :meth:`problem`)."""
        return ((self.low is None or (value > self.low if self.low_open else value >= self.low))
                and (self.high is None or (value < self.high if self.high_open else value <= self.high)))

    def contains_all(self, values: np.ndarray) -> np.ndarray:
        """Element-wise :meth:`contains` of a float array (NaN is outside)."""
        inside = np.isfinite(values)
        if self.low is not None:
            inside &= (values > self.low) if self.low_open else (values >= self.low)
        if self.high is not None:
            inside &= (values < self.high) if self.high_open else (values <= self.high)
        return inside

    def problem(self, value) -> str | None:
        """Why ``value`` is not allowed (``is not a finite number``, ``is out of range``, ``is not a
        whole number``), without the key or the allowed text; None if it is allowed."""
        if self.integer and not is_integer(value):
            if is_finite_real(value) and float(value) == int(value):
                pass  # 3.0 for a count: whole, taken as 3
            else:
                return "is not a whole number" if is_finite_real(value) else "is not an integer"
        if not is_finite_real(value):
            return "is not a finite number"
        if not self.contains(float(value)):
            return "is out of range"
        return None

    def check(self, value, where: str, key: str) -> int | float:
        """``value`` if allowed (an int stays an int, a whole float for an integer range becomes one),
        else one :class:`TugwarInputError` line naming ``where``, ``key``, the value and what is allowed."""
        why = self.problem(value)
        if why is not None:
            raise TugwarInputError(problem_line(where, key, value, why, self.allowed()))
        if self.integer:
            return int(value)
        return int(value) if is_integer(value) else float(value)
