"""ROS time stamps to and from seconds: one home for the nodes' conversions."""

from __future__ import annotations

from builtin_interfaces.msg import Time as TimeMsg


def header_seconds(header) -> float:
    """A message header's stamp in seconds (0: unstamped, ROS's convention)."""
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def header_nanoseconds(header) -> int:
    """A message header's stamp in integer ns: differences of these are exact, where two float
    seconds of a wall-clock epoch (~1.8e9 s) differ by up to ~3e-8 s of rounding."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def stamp_of(seconds: float, origin_ns: int) -> TimeMsg:
    """The stamp ``seconds`` after ``origin_ns`` (ns since the clock's epoch), to the nanosecond."""
    total = origin_ns + int(round(seconds * 1e9))
    return TimeMsg(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)
