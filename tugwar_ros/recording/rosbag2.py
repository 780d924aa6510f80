"""rosbag2's own metadata record, so that ``ros2 bag info`` reads a recording as one of its own.

rosbag2's MCAP storage plugin (``rosbag2_storage_mcap``, Jazzy) writes a Metadata record named
``rosbag2`` with one key, ``serialized_metadata``: the bag's ``BagMetadata`` as YAML (the encoding
of ``rosbag2_storage/yaml.hpp``, version 9), once when the bag is opened and again when it is
closed; a reader takes the last one.  Without it ``ros2 bag info`` shows "ROS Distro: unknown".
The writer does the same: at open (no topics yet) and at close (every topic and its count).
"""

from __future__ import annotations

import os

import yaml

METADATA_NAME = "rosbag2"
METADATA_KEY = "serialized_metadata"
VERSION = 9  # rosbag2_storage::BagMetadata::version in Jazzy
DEFAULT_DISTRO = "jazzy"
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def ros_distro() -> str:
    """``ROS_DISTRO`` as rosbag2 records it, ``jazzy`` when unset (the wheels this package runs on)."""
    return os.environ.get("ROS_DISTRO", "") or DEFAULT_DISTRO


def _profiles(text: str) -> list:
    """The channel's ``offered_qos_profiles`` YAML as the list version 9 embeds (not a string)."""
    from tugwar_ros.errors import TugwarInputError
    from tugwar_ros.io.schema import load_yaml_text

    try:
        profiles = load_yaml_text(text, "offered_qos_profiles") if text else []
    except TugwarInputError:  # a recovered file's channel may carry anything: leave the offers out
        return []
    return profiles if isinstance(profiles, list) else []


def bag_metadata(file_name: str, topics, start_time: int, end_time: int, message_count: int) -> dict:
    """BagMetadata (version 9) of one MCAP file.

    ``topics``: (topic name, type name, serialization format, offered_qos_profiles YAML,
    type description hash, message count) per channel; times in ns since the epoch.
    """
    duration = max(int(end_time) - int(start_time), 0) if message_count else 0
    start = int(start_time) if message_count else 0
    return {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": int(message_count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": type_name, "serialization_format": encoding,
                                "offered_qos_profiles": _profiles(qos), "type_description_hash": type_hash},
             "message_count": int(count)}
            for name, type_name, encoding, qos, type_hash, count in topics],
        "compression_format": "",
        "compression_mode": "",  # chunk compression is MCAP's own; rosbag2's file/message modes are not used
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": int(message_count)}],
        "custom_data": {},
        "ros_distro": ros_distro(),
    }


def serialized_metadata(*args, **kwargs) -> dict[str, str]:
    """The ``rosbag2`` Metadata record's string map: ``{"serialized_metadata": <YAML>}``."""
    # libyaml's dumper when built in: the same text, ~10x faster for a file of thousands of topics
    text = yaml.dump(bag_metadata(*args, **kwargs), Dumper=_DUMPER, sort_keys=False, default_flow_style=False)
    return {METADATA_KEY: text}
