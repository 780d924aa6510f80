"""What a recording saves so it can be understood later: run facts, lab and motor files, parameters.

Conventions (read back by ``tugwar report``):

* Metadata ``tugwar_ros``: package version, ROS distro, RMW, host, command line, start time;
* Attachment ``lab/<file name>``: the lab file as it was; ``motors/<file name>``: every motor file
  the lab's fleet names (resolved like ``tugwar lab`` does: relative to the lab file, else a
  shipped motor name); other files given by the user under ``files/<file name>``;
* Metadata ``parameters/<namespace>/<node>`` (``parameters`` + the fully qualified node name): each node's parameters, name -> YAML value.
"""

from __future__ import annotations

import os
import platform
import socket
import sys
import time
from pathlib import Path

import yaml

from tugwar_ros.errors import TugwarInputError

RUN_METADATA = "tugwar_ros"
PARAMETERS_PREFIX = "parameters"  # + the node's fully qualified name, "/lab/selector"
LAB_PREFIX = "lab/"
MOTOR_PREFIX = "motors/"
FILE_PREFIX = "files/"


def run_metadata(domain_id: int | None = None) -> dict[str, str]:
    """Facts about this run that a reader a year from now will want."""
    from tugwar_ros import __version__

    return {
        "package": "tugwar_ros",
        "package_version": __version__,
        "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
        "rmw_implementation": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        "ros_domain_id": str(domain_id) if domain_id is not None else os.environ.get("ROS_DOMAIN_ID", "0"),
        "host": socket.gethostname(),
        "python": platform.python_version(),
        "command_line": " ".join(sys.argv),
        "start_time_unix_ns": str(time.time_ns()),
    }


def _read(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        raise TugwarInputError(f"{what} {path}: {error.strerror or error}") from None


def lab_files(lab_path) -> list[tuple[str, bytes, str]]:
    """(attachment name, bytes, media type) for the lab file and every motor file of its fleet."""
    from tugwar_ros.io.paths import resolve_motor_path

    lab_path = Path(lab_path)
    text = _read(lab_path, "lab file")
    files = [(LAB_PREFIX + lab_path.name, text, "application/yaml")]
    try:
        lab = yaml.safe_load(text) or {}
    except yaml.YAMLError as error:
        raise TugwarInputError(f"lab file {lab_path}: not YAML ({str(error).splitlines()[0]})") from None
    fleet = lab.get("fleet", []) if isinstance(lab, dict) else []
    seen = set()
    for member in fleet if isinstance(fleet, list) else []:
        motor = member.get("motor") if isinstance(member, dict) else None
        if not isinstance(motor, str):
            continue
        candidate = (lab_path.parent / motor)
        path = candidate if candidate.is_file() else resolve_motor_path(motor)
        if path in seen:
            continue
        seen.add(path)
        files.append((MOTOR_PREFIX + Path(path).name, _read(Path(path), "motor file"), "application/yaml"))
    return files


def extra_file(path) -> tuple[str, bytes, str]:
    """(``files/<file name>``, bytes, media type) of any other file to save with a run."""
    path = Path(path)
    data = _read(path, "file to attach")
    media_type = "application/yaml" if path.suffix in (".yaml", ".yml") else "application/octet-stream"
    return FILE_PREFIX + path.name, data, media_type


def parameters_metadata(parameters: dict) -> dict[str, str]:
    """name -> value as one-line YAML (what ``ros2 param dump`` would print)."""
    return {name: yaml.safe_dump(value, default_flow_style=True, width=10**9).strip().removesuffix("...").strip()
            for name, value in sorted(parameters.items())}


def parameter_value(value):
    """An rcl_interfaces/ParameterValue as a plain Python value."""
    kind = value.type
    return {1: lambda: value.bool_value, 2: lambda: value.integer_value, 3: lambda: value.double_value,
            4: lambda: value.string_value, 5: lambda: [int.from_bytes(b, 'little') if isinstance(b, bytes) else int(b) for b in value.byte_array_value],
            6: lambda: list(value.bool_array_value), 7: lambda: list(value.integer_array_value),
            8: lambda: list(value.double_array_value), 9: lambda: list(value.string_array_value)}.get(kind, lambda: None)()
