"""Message definitions for MCAP schemas, as rosbag2's ``rosbag2_storage_mcap`` writes them.

A schema is named ``pkg/msg/Type``, has encoding ``ros2msg`` and holds the full definition text:
the root ``.msg`` file as installed in ``share/<pkg>/msg/``, then every message it depends on,
each after a line of 80 ``=`` and a ``MSG: pkg/Type`` line (dependencies depth first, each
package's dependencies in sorted order, each type once), which is what ``mcap_ros2`` (Foxglove)
and ``ros2 bag`` parse.  The RIHS01 type hash comes from the ``.json`` type description that
rosidl installs next to the ``.msg`` file.  Reading back, :func:`message_decoder` decodes a
recording's messages from its own schema text, without rclpy.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import json
import re
from pathlib import Path

from tugwar_ros.errors import TugwarInputError

SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SEPARATOR = "=" * 80

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring"})

_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")
_FIELD_TYPE = re.compile(r"^([A-Za-z][A-Za-z0-9_/]*)")


def split_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type); anything else is a TugwarInputError."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise TugwarInputError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(2)


def full_type_name(type_name: str) -> str:
    """The ``pkg/msg/Type`` spelling rosbag2 uses for schema names and topic types."""
    package, name = split_type_name(type_name)
    return f"{package}/msg/{name}"


def _share_directory(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package, print_warning=False))
    except (PackageNotFoundError, LookupError, ValueError) as error:
        raise TugwarInputError(f"message package {package!r} is not installed (ament index: {error})") from None
    except OSError as error:  # no AMENT_PREFIX_PATH at all
        raise TugwarInputError(f"message package {package!r}: no ament index to look it up in ({error}); allowed: "
                               "AMENT_PREFIX_PATH set to the ROS 2 install (the venv, with the wheels)") from None


@functools.cache
def message_file_text(type_name: str) -> str:
    """The installed ``share/<pkg>/msg/<Type>.msg`` text of one message type."""
    package, name = split_type_name(type_name)
    path = _share_directory(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except OSError:
        raise TugwarInputError(f"no message definition {path} for {type_name}") from None


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of one ``.msg`` text as sorted ``pkg/Type`` names."""
    found = set()
    for raw_line in text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        match = _FIELD_TYPE.match(line)
        if not match:
            continue
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        if "/" in field_type:
            dependency_package, dependency_name = split_type_name(field_type)
            found.add(f"{dependency_package}/{dependency_name}")
        elif field_type == "Header":
            found.add("std_msgs/Header")
        else:
            found.add(f"{package}/{field_type}")
    return sorted(found)


@functools.cache
def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition text of ``type_name`` with all its dependencies."""
    seen: set[str] = set()

    def append(name: str) -> str:
        package, _ = split_type_name(name)
        text = message_file_text(name)
        result = text
        for dependency in dependencies(text, package):
            if dependency in seen:
                continue
            seen.add(dependency)
            result += f"\n{SEPARATOR}\nMSG: {dependency}\n" + append(dependency)
        return result

    return append(type_name)


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type-description hash of ``type_name`` from its installed ``.json``, or ''."""
    package, name = split_type_name(type_name)
    path = _share_directory(package) / "msg" / f"{name}.json"
    try:
        description = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    wanted = full_type_name(type_name)
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == wanted:
            return str(entry.get("hash_string", ""))
    return ""


@functools.cache
def message_class(type_name: str):
    """The generated Python class of ``type_name`` (needed for type support, not for decoding).

    A type name comes from a recording or the ROS graph: it is data.  Only a package that has a
    ``msg`` subpackage (found without importing it) is imported, so a name like
    ``antigravity/msg/X`` never makes Python import (and run) a module of that name."""
    package, name = split_type_name(type_name)
    try:  # found, not imported: a ROS message package is a package with a msg subpackage
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if not any((Path(location) / "msg" / "__init__.py").is_file() for location in locations):
        raise TugwarInputError(f"message type {type_name} is not installed (no ROS message package {package!r})")
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise TugwarInputError(f"message type {type_name} is not installed "
                               f"(no Python module {package}.msg.{name})") from None


def message_decoder(topic: str, name: str, encoding: str, data: bytes):
    """The decoder of one recorded schema: CDR bytes -> a message with the schema's fields, built from
    the schema's own definition text as a ros2msg decoder (mcap_ros2, Foxglove) builds it, so reading
    a recording back needs neither rclpy nor the message packages.  A schema it cannot be built from
    is refused in one line."""
    if encoding != SCHEMA_ENCODING:
        raise TugwarInputError(f"{topic}: schema {name!r} has encoding {encoding!r}; "
                               f"only {SCHEMA_ENCODING} is supported")
    import contextlib
    import io

    try:
        from mcap_ros2._dynamic import generate_dynamic

        text = bytes(data).decode("utf-8")
        with contextlib.redirect_stderr(io.StringIO()):  # its parser prints "Error with: ..." before raising
            decoders = generate_dynamic(name, text)
        if name not in decoders:
            raise ValueError("root type missing")
    except Exception as error:  # noqa: BLE001 - any parse failure of the definition text
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise TugwarInputError(f"{topic}: schema {name} cannot be decoded ({reason[:120]})") from None
    return decoders[name]


def check_schema(topic: str, name: str, encoding: str, data: bytes) -> None:
    """Refuse a schema that a ros2msg decoder (mcap_ros2, Foxglove) cannot build a decoder from."""
    message_decoder(topic, name, encoding, data)
