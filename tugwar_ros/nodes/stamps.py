"""ROS time stamps from seconds: the message half of :mod:`tugwar_ros.stamps` (the arithmetic)."""

from __future__ import annotations

from builtin_interfaces.msg import Time as TimeMsg

from tugwar_ros.stamps import nanoseconds_after, stamp_parts


def stamp_of(seconds: float, origin_ns: int) -> TimeMsg:
    """The stamp ``seconds`` after ``origin_ns`` (ns since the clock's epoch), to the nanosecond."""
    sec, nanosec = stamp_parts(nanoseconds_after(origin_ns, seconds))
    return TimeMsg(sec=sec, nanosec=nanosec)
