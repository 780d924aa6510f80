"""The benchmarks' command-line checks: each refuses a bad value in one line through ``parser.error``
(exit 2) naming the option, the value and what is allowed, right after ``parse_args``.

Imported as ``limits`` (``python bench/x.py`` puts bench/ first on sys.path; the tests insert it).
"""

from __future__ import annotations

import argparse
import math
import os

MAX_SEED = 2**32 - 1  # seeds: integers 0 .. 2**32 - 1
MAX_LIST = 8  # sizes, counts, seed sets and the like in one run
MAX_SECONDS = 3600.0  # sim or wall seconds one measurement may ask for


def check_int(parser: argparse.ArgumentParser, option: str, value: int, low: int, high: int,
              allowed: str | None = None) -> int:
    """``value`` if ``low <= value <= high``; otherwise refused."""
    if not low <= value <= high:
        parser.error(f"{option} {value}: allowed {allowed or f'integers {low} .. {high}'}")
    return value


def check_seed(parser: argparse.ArgumentParser, option: str, value: int) -> int:
    """A seed: an integer 0 .. 2**32 - 1."""
    return check_int(parser, option, value, 0, MAX_SEED, f"integers 0 .. {MAX_SEED} (2**32 - 1)")


def check_float(parser: argparse.ArgumentParser, option: str, value: float, low: float, high: float,
                low_open: bool = False, unit: str = "") -> float:
    """``value`` if finite and in [low, high] ((low, high] if ``low_open``); otherwise refused."""
    inside = low < value <= high if low_open else low <= value <= high
    if not (math.isfinite(value) and inside):
        parser.error(f"{option} {value!r}: allowed finite numbers {'(' if low_open else '['}{low:g}, {high:g}]{unit}")
    return value


def int_list(parser: argparse.ArgumentParser, option: str, text: str, low: int, high: int,
             most: int = MAX_LIST, allowed: str | None = None) -> list[int]:
    """Comma-separated distinct integers in ``low .. high``, 1 .. ``most`` of them."""
    try:
        values = [int(item) for item in text.split(",")]
    except ValueError:
        parser.error(f"{option} {text!r}: allowed comma-separated integers, e.g. {low},{min(low + 1, high)}")
    return _distinct(parser, option, text, values, most, allowed or f"integers {low} .. {high}",
                     lambda value: low <= value <= high)


def name_list(parser: argparse.ArgumentParser, option: str, text: str, names, most: int | None = None) -> list[str]:
    """Comma-separated distinct names, each one of ``names``."""
    values = text.split(",")
    unknown = [value for value in values if value not in names]
    if unknown:
        parser.error(f"{option} {text!r}: {', '.join(map(repr, unknown))} unknown; allowed: {', '.join(names)}")
    return _distinct(parser, option, text, values, most or len(names), f"one of {', '.join(names)}", lambda _: True)


def _distinct(parser, option, text, values, most, allowed, fits):
    wrong = [value for value in values if not fits(value)]
    if wrong:
        parser.error(f"{option} {text!r}: {', '.join(map(str, wrong))} out of range; allowed: {allowed}")
    repeated = sorted({value for value in values if values.count(value) > 1}, key=values.index)
    if repeated:
        parser.error(f"{option} {text!r}: {', '.join(map(str, repeated))} given more than once; allowed: each at most once")
    if len(values) > most:
        parser.error(f"{option} {text!r}: {len(values)} values; allowed 1 .. {most}")
    return values


def max_jobs(default: int = 1) -> int:
    """The most parallel processes ``--jobs`` may ask for: the machine's CPUs (never below the
    script's default, so that the shipped default runs everywhere)."""
    return max(default, os.cpu_count() or 1)


def workers(parser: argparse.ArgumentParser, jobs: int, tasks: int, default: int = 2, option: str = "--jobs") -> int:
    """The processes to start: ``jobs`` checked against 1 .. :func:`max_jobs`, no more than ``tasks``."""
    most, cpus = max_jobs(default), os.cpu_count() or 1
    check_int(parser, option, jobs, 1, most, f"integers 1 .. {most} (this machine's {cpus} CPUs"
              + (f", and the default {default})" if most > cpus else ")"))
    return max(1, min(jobs, tasks))
