"""Motor files (YAML): reading with one-line errors, and writing.

```yaml
name: fig6_triple
drag_ratio: 0.5            # rho = c_par / c_perp, optional, default 0.5
helices:
  - chirality: 1           # h: +1 right-handed, -1 left-handed
    pitch_angle: 0.785398  # theta, rad, 0 < theta < pi/2
    turns: 4               # n > 0
    radius: 1.0            # R_hat > 0, optional, default 1
    wire_radius: 1.0       # r_hat > 0, optional, default 1
    magnetization: 6.0     # M_hat >= 0
    drag: 1.0              # c_perp_hat > 0, optional, default 1
```
"""

from __future__ import annotations

from pathlib import Path

import yaml

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.schema import MAX_NAME_LENGTH, check_keys, number, read_yaml
from tugwar_ros.model.motor import DEFAULT_DRAG_RATIO, HELIX_FIELDS, REQUIRED_HELIX_FIELDS, Helix, Motor

MOTOR_KEYS = ("name", "drag_ratio", "helices", "description")


MAX_HELICES = 64  # a multi-helical motor has a handful; the model's cost grows with the count


def check_motor_name(name, source: str) -> None:
    """A motor's name: a non-empty string of at most MAX_NAME_LENGTH characters, or one line."""
    if not isinstance(name, str) or not name.strip() or len(name) > MAX_NAME_LENGTH:
        raise TugwarInputError(f"{source}: name = {str(name)[:60]!r} is invalid; allowed: a non-empty string of "
                               f"at most {MAX_NAME_LENGTH} characters")


def motor_from_mapping(data, source: str = "motor") -> Motor:
    """Build a :class:`Motor` from parsed YAML; ``source`` (a file name) prefixes every error."""
    if not isinstance(data, dict):
        kind = "empty" if data is None else type(data).__name__
        raise TugwarInputError(f"{source}: the motor must be a mapping with keys name, helices; got {kind}")
    check_keys(data, source, MOTOR_KEYS, required=("name", "helices"))
    name = data["name"]
    check_motor_name(name, source)
    where = f"{source}: motor '{name}'"
    helices_data = data["helices"]
    if not isinstance(helices_data, list) or not helices_data:
        raise TugwarInputError(f"{where}: helices must be a non-empty list of mappings")
    if len(helices_data) > MAX_HELICES:
        raise TugwarInputError(f"{where}: {len(helices_data)} helices; allowed: 1..{MAX_HELICES}")
    helices = []
    for index, entry in enumerate(helices_data, start=1):
        here = f"{where}, helix {index}"
        if not isinstance(entry, dict):
            raise TugwarInputError(f"{here}: must be a mapping with keys {', '.join(REQUIRED_HELIX_FIELDS)}")
        check_keys(entry, here, HELIX_FIELDS, required=REQUIRED_HELIX_FIELDS)
        values = {key: number(value, here, key) for key, value in entry.items()}
        helices.append(Helix(**values))
    drag_ratio = number(data.get("drag_ratio", DEFAULT_DRAG_RATIO), where, "drag_ratio")
    description = str(data.get("description", ""))
    try:
        return Motor(name=name, helices=tuple(helices), drag_ratio=drag_ratio, description=description)
    except TugwarInputError as error:
        raise TugwarInputError(f"{source}: {error}") from None


def load_motor(path: Path | str) -> Motor:
    """Read and validate one motor file."""
    return motor_from_mapping(read_yaml(path, "motor file"), str(path))


def motor_to_mapping(motor: Motor) -> dict:
    data = {"name": motor.name}
    if motor.description:
        data["description"] = motor.description
    data["drag_ratio"] = float(motor.drag_ratio)
    data["helices"] = [
        {name: (int(getattr(h, name)) if name == "chirality" else float(getattr(h, name))) for name in HELIX_FIELDS}
        for h in motor.helices
    ]
    return data


def dump_motor(motor: Motor) -> str:
    """The motor as YAML text that :func:`load_motor` reads back to an equal motor."""
    return yaml.safe_dump(motor_to_mapping(motor), sort_keys=False, default_flow_style=False)


def save_motor(motor: Motor, path: Path | str) -> None:
    Path(path).write_text(dump_motor(motor), encoding="utf-8")
