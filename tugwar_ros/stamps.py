"""Time stamps to and from seconds, without ROS: one home for the arithmetic of ``sec``/``nanosec``.

A header here is anything with ``stamp.sec`` and ``stamp.nanosec`` (an rclpy message, or one
decoded from a recording by :mod:`tugwar_ros.recording.schema`); the ROS message types themselves
are built in :mod:`tugwar_ros.nodes.stamps`.
"""

from __future__ import annotations

NANOSECONDS_PER_SECOND = 1_000_000_000


def header_seconds(header) -> float:
    """A message header's stamp in seconds (0: unstamped, ROS's convention)."""
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def header_nanoseconds(header) -> int:
    """A message header's stamp in integer ns: differences of these are exact, where two float
    seconds of a wall-clock epoch (~1.8e9 s) differ by up to ~3e-8 s of rounding."""
    return header.stamp.sec * NANOSECONDS_PER_SECOND + header.stamp.nanosec


def nanoseconds_after(origin_ns: int, seconds: float) -> int:
    """The time ``seconds`` after ``origin_ns`` (ns since the clock's epoch), rounded to the nanosecond."""
    return origin_ns + int(round(seconds * 1e9))


def stamp_parts(nanoseconds: int) -> tuple[int, int]:
    """(sec, nanosec) of a time in integer ns since the clock's epoch, as a stamp holds it."""
    return divmod(nanoseconds, NANOSECONDS_PER_SECOND)
