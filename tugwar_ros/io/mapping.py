"""Checks shared by the YAML readers: a mapping's keys against what is allowed and required."""

from __future__ import annotations

from typing import Iterable

from tugwar_ros.errors import TugwarInputError


def check_keys(entry: dict, where: str, allowed: Iterable[str], required: Iterable[str] = ()) -> None:
    """Refuse, in one line naming ``where``, the first unknown key, then the first missing one."""
    allowed, required = tuple(allowed), tuple(required)
    unknown = sorted(set(map(str, entry)) - set(allowed))
    if unknown:
        raise TugwarInputError(f"{where}: unknown key '{unknown[0]}'; allowed: {', '.join(allowed)}")
    missing = [key for key in required if key not in entry]
    if missing:
        raise TugwarInputError(f"{where}: missing key '{missing[0]}'; required: {', '.join(required)}")
