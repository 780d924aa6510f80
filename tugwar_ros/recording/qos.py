"""QoS profiles in the ``offered_qos_profiles`` channel metadata, in rosbag2's Jazzy format.

rosbag2 (metadata version 9, Jazzy) stores the QoS of every publisher of a topic as a YAML list,
policies spelled as strings (``keep_last``, ``reliable``, ``volatile``, ``automatic``, ...) and
durations as ``{sec, nsec}`` (infinite: 9223372036 s 854775807 ns).  Without a ``rosbag2``
metadata record in the file its MCAP reader assumes the current version, so this is the format to
write.  Reading also accepts the integer spelling of older files (version <= 8).
"""

from __future__ import annotations

from tugwar_ros.errors import TugwarInputError

INFINITE_NANOSECONDS = 9223372036854775807

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown", 5: "best_available"}


def _name(table: dict, value) -> str:
    return table.get(int(value), "unknown")


def _code(table: dict, value, field: str) -> int:
    if isinstance(value, bool):
        raise TugwarInputError(f"offered_qos_profiles: {field} = {value!r} is not a policy")
    if isinstance(value, int):
        return value
    for code, name in table.items():
        if name == str(value).strip().lower():
            return code
    raise TugwarInputError(f"offered_qos_profiles: {field} = {value!r}; allowed: {', '.join(table.values())}")


def _duration_yaml(nanoseconds: int, indent: str) -> str:
    nanoseconds = min(int(nanoseconds), INFINITE_NANOSECONDS)
    return f"\n{indent}  sec: {nanoseconds // 1_000_000_000}\n{indent}  nsec: {nanoseconds % 1_000_000_000}"


def profile_yaml(profile) -> str:
    """One rclpy QoSProfile as a rosbag2 YAML list item (``- history: ...``)."""
    lines = [
        f"- history: {_name(_HISTORY, profile.history)}",
        f"  depth: {int(profile.depth)}",
        f"  reliability: {_name(_RELIABILITY, profile.reliability)}",
        f"  durability: {_name(_DURABILITY, profile.durability)}",
        "  deadline:" + _duration_yaml(profile.deadline.nanoseconds, "  "),
        "  lifespan:" + _duration_yaml(profile.lifespan.nanoseconds, "  "),
        f"  liveliness: {_name(_LIVELINESS, profile.liveliness)}",
        "  liveliness_lease_duration:" + _duration_yaml(profile.liveliness_lease_duration.nanoseconds, "  "),
        f"  avoid_ros_namespace_conventions: {'true' if profile.avoid_ros_namespace_conventions else 'false'}",
    ]
    return "\n".join(lines)


def profiles_yaml(profiles) -> str:
    """The ``offered_qos_profiles`` value for a list of rclpy QoSProfiles ('' when empty)."""
    return "\n".join(profile_yaml(profile) for profile in profiles)


def _duration(node, field: str):
    from rclpy.duration import Duration

    if not isinstance(node, dict) or "sec" not in node or "nsec" not in node:
        raise TugwarInputError(f"offered_qos_profiles: {field} must be a mapping with sec and nsec")
    try:
        nanoseconds = int(node["sec"]) * 1_000_000_000 + int(node["nsec"])
    except (TypeError, ValueError, OverflowError):
        raise TugwarInputError(f"offered_qos_profiles: {field} sec/nsec must be integers") from None
    return Duration(nanoseconds=min(max(nanoseconds, 0), INFINITE_NANOSECONDS))


MAX_DEPTH = 100_000  # a recorded history depth is capped: a publisher's queue is allocated from it


def parse_profiles(text: str) -> list:
    """``offered_qos_profiles`` YAML -> rclpy QoSProfiles (unknown history taken as keep_last)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    if not text or not text.strip():
        return []
    from tugwar_ros.io.schema import load_yaml_text

    items = load_yaml_text(text, "offered_qos_profiles")  # from a recording: capped like any YAML we read
    if not isinstance(items, list):
        raise TugwarInputError("offered_qos_profiles must be a YAML list of profiles")
    profiles = []
    for item in items:
        if not isinstance(item, dict):
            raise TugwarInputError("offered_qos_profiles: each profile must be a mapping")
        history = _code(_HISTORY, item.get("history", "keep_last"), "history")
        if history not in (1, 2):
            history = 1
        try:
            depth = min(max(int(item.get("depth", 10) or 10), 1), MAX_DEPTH)
        except (TypeError, ValueError, OverflowError):
            raise TugwarInputError(f"offered_qos_profiles: depth = {str(item.get('depth'))[:30]!r} is not an "
                                   "integer") from None
        reliability = _code(_RELIABILITY, item.get("reliability", "reliable"), "reliability")
        durability = _code(_DURABILITY, item.get("durability", "volatile"), "durability")
        liveliness = _code(_LIVELINESS, item.get("liveliness", "automatic"), "liveliness")
        profile = QoSProfile(
            history=HistoryPolicy(history), depth=depth,
            reliability=ReliabilityPolicy(reliability if reliability in (0, 1, 2, 4) else 1),
            durability=DurabilityPolicy(durability if durability in (0, 1, 2, 4) else 2),
            liveliness=LivelinessPolicy(liveliness if liveliness in (0, 1, 3, 5) else 1),
            avoid_ros_namespace_conventions=bool(item.get("avoid_ros_namespace_conventions", False)))
        for field in ("deadline", "lifespan", "liveliness_lease_duration"):
            if field in item:
                setattr(profile, field, _duration(item[field], field))
        profiles.append(profile)
    return profiles


def subscription_profile(offered, depth: int):
    """What a recorder requests to receive from all these publishers (rosbag2's adaptation).

    Reliable only if every publisher is reliable, transient-local only if every publisher is;
    history keep-last with ``depth`` so that bursts are not dropped.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def playback_profile(offered, depth: int):
    """What a replay offers: the recorded offer when all publishers agreed, else the default.

    Like ``ros2 bag play``: the first profile (history reset to keep-last ``depth``) if the
    profiles agree in every policy that affects compatibility, else reliable/volatile.
    """
    from rclpy.qos import HistoryPolicy, QoSProfile

    if not offered:
        return QoSProfile(depth=depth)

    def key(profile):
        return (profile.reliability, profile.durability, profile.deadline.nanoseconds,
                profile.liveliness, profile.liveliness_lease_duration.nanoseconds)

    if any(key(profile) != key(offered[0]) for profile in offered[1:]):
        return QoSProfile(depth=depth)
    first = offered[0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=first.reliability,
        durability=first.durability, deadline=first.deadline, lifespan=first.lifespan,
        liveliness=first.liveliness, liveliness_lease_duration=first.liveliness_lease_duration,
        avoid_ros_namespace_conventions=first.avoid_ros_namespace_conventions)
