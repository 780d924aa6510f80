"""Lab files (YAML): the fleet of motors, their start positions and goals, and the lab's scales.

```yaml
length_scale: 1.0e-6              # R, m: nondimensional length -> metres
characteristic_frequency: 6.2832  # Omega, rad/s, at reference_field (f = 2 pi F / Omega)
reference_field: 0.005            # T; Omega is linear in the field amplitude (Eq 15)
rotation_axis: [0.0, 0.0, 1.0]    # optional, the field's rotation axis = the swimming axis, lab frame
temperature: 0.0                  # optional, K; > 0 adds Brownian motion (needs `physical`)
seed: 1                           # optional, seeds fabrication error and thermal noise
fleet:
  - {name: alpha, motor: motors/fig5.yaml, position: [0.0, 0.0, 0.0], goal: [0.0, 0.0, 2.0e-5],
     fabrication_error: 0.0}      # goal and fabrication_error (3 sigma, relative) are optional
```

Instead of ``characteristic_frequency`` a lab may give the physical parameters of Eq (15),
``physical: {magnetization: A/m, wire_radius: m, viscosity: Pa s}``; Omega then follows from
:class:`~tugwar_ros.model.units.PhysicalScales` at ``reference_field``, and thermal noise becomes
available.  Motor paths are relative to the lab file, or to the shipped ``config/`` directory.
Every error is one :class:`TugwarInputError` line naming the file, the key, the value and what is
allowed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.io.mapping import check_keys
from tugwar_ros.io.motor_file import load_motor, read_yaml
from tugwar_ros.io.paths import config_directory
from tugwar_ros.model.motor import Motor
from tugwar_ros.model.units import WATER_VISCOSITY, PhysicalScales

LAB_KEYS = ("length_scale", "characteristic_frequency", "reference_field", "physical", "rotation_axis",
            "temperature", "seed", "fleet", "description")
FLEET_KEYS = ("name", "motor", "position", "goal", "fabrication_error")
PHYSICAL_KEYS = ("magnetization", "wire_radius", "viscosity")
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")  # a valid ROS topic name token
AXIS_TOLERANCE = 1e-9  # m: how far off its swimming line a goal may lie


@dataclass(frozen=True)
class FleetMember:
    """One motor of the lab: its design, where it starts, where it should go (SI, lab frame)."""

    name: str
    motor: Motor
    motor_path: Path
    position: np.ndarray  # (3,), m
    goal: np.ndarray | None  # (3,), m, on the motor's swimming line
    fabrication_error: float = 0.0  # 3 sigma relative error of every design feature (Monte Carlo)


@dataclass(frozen=True)
class Lab:
    """A parsed lab file.

    Attributes:
        length_scale: R, m.
        characteristic_frequency: Omega at ``reference_field``, rad/s.
        reference_field: T.
        rotation_axis: unit vector, lab frame.
        fleet: the motors, in fleet order (the order of ``swimmers/poses``).
        physical: the Eq (15) scales when the file gave them (needed for thermal noise), else None.
        temperature: K, 0 = no thermal noise.
        seed: random seed for fabrication error and noise.
    """

    path: Path
    length_scale: float
    characteristic_frequency: float
    reference_field: float
    rotation_axis: np.ndarray
    fleet: tuple[FleetMember, ...]
    physical: PhysicalScales | None = None
    temperature: float = 0.0
    seed: int = 0
    description: str = field(default="", compare=False)

    @property
    def names(self) -> list[str]:
        return [member.name for member in self.fleet]

    @property
    def motors(self) -> list[Motor]:
        return [member.motor for member in self.fleet]

    def characteristic_frequency_at(self, amplitude: float) -> float:
        """Omega_B = Omega * B / B_ref, rad/s (Eq 15 is linear in the field amplitude)."""
        return self.characteristic_frequency * amplitude / self.reference_field

    def positions(self) -> np.ndarray:
        return np.array([member.position for member in self.fleet])

    def goals(self) -> np.ndarray:
        """(M, 3) goals; a motor without a goal keeps its start position as goal."""
        return np.array([member.position if member.goal is None else member.goal for member in self.fleet])


def _positive(data: dict, key: str, where: str, *, default=None, allow_zero: bool = False) -> float:
    if key not in data:
        if default is None:
            raise TugwarInputError(f"{where}: missing key '{key}'; required: a number > 0")
        return default
    value = data[key]
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        allowed = "a number >= 0" if allow_zero else "a number > 0"
        raise TugwarInputError(f"{where}: {key} = {value!r} is out of range; allowed: {allowed}")
    return float(value)


def _vector(value, where: str, key: str) -> np.ndarray:
    ok = (isinstance(value, (list, tuple)) and len(value) == 3
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value))
    if not ok:
        raise TugwarInputError(f"{where}: {key} = {value!r} is invalid; allowed: a list of 3 finite numbers (m)")
    return np.asarray(value, dtype=float)


def _resolve_motor(value, lab_path: Path, where: str) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise TugwarInputError(f"{where}: motor = {value!r} is invalid; allowed: a motor file path")
    candidate = Path(value).expanduser()
    if candidate.is_absolute():
        return candidate
    for base in (lab_path.parent, config_directory()):
        if (base / candidate).is_file():
            return base / candidate
    shipped = config_directory() / "motors" / f"{value}.yaml"  # a shipped motor's name: fig5
    if shipped.is_file():
        return shipped
    raise TugwarInputError(f"{where}: motor = {value!r}: no such file (looked next to {lab_path} and in "
                           f"{config_directory()}); allowed: a motor file path or a shipped motor name")


def lab_from_mapping(data, path: Path | str = "lab") -> Lab:
    """Build a :class:`Lab` from parsed YAML; every error names ``path``."""
    path = Path(path)
    source = str(path)
    if not isinstance(data, dict):
        kind = "empty" if data is None else type(data).__name__
        raise TugwarInputError(f"{source}: the lab must be a mapping with keys length_scale, reference_field, fleet; "
                               f"got {kind}")
    check_keys(data, source, LAB_KEYS)
    length_scale = _positive(data, "length_scale", source)
    reference_field = _positive(data, "reference_field", source)
    physical = None
    if ("characteristic_frequency" in data) == ("physical" in data):
        raise TugwarInputError(f"{source}: give exactly one of 'characteristic_frequency' (rad/s) or 'physical' "
                               "(magnetization, wire_radius, viscosity)")
    if "physical" in data:
        block, here = data["physical"], f"{source}: physical"
        if not isinstance(block, dict):
            raise TugwarInputError(f"{here}: must be a mapping with keys {', '.join(PHYSICAL_KEYS)}")
        check_keys(block, here, PHYSICAL_KEYS)
        physical = PhysicalScales(
            field=reference_field, length_scale=length_scale,
            magnetization=_positive(block, "magnetization", here),
            wire_radius=_positive(block, "wire_radius", here),
            viscosity=_positive(block, "viscosity", here, default=WATER_VISCOSITY))
        try:
            characteristic_frequency = physical.characteristic_frequency
        except TugwarInputError as error:
            raise TugwarInputError(f"{here}: {error}") from None
    else:
        characteristic_frequency = _positive(data, "characteristic_frequency", source)
    axis = _vector(data.get("rotation_axis", [0.0, 0.0, 1.0]), source, "rotation_axis")
    if np.linalg.norm(axis) < 1e-12:
        raise TugwarInputError(f"{source}: rotation_axis = {data['rotation_axis']!r} is zero; allowed: a nonzero vector")
    axis = axis / np.linalg.norm(axis)
    temperature = _positive(data, "temperature", source, default=0.0, allow_zero=True)
    if temperature > 0 and physical is None:
        raise TugwarInputError(f"{source}: temperature = {temperature:g} K needs physical units for the "
                               "fluctuation-dissipation relation (Eq 46); allowed: add 'physical' "
                               "(magnetization, wire_radius, viscosity) instead of characteristic_frequency, "
                               "or temperature: 0")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise TugwarInputError(f"{source}: seed = {seed!r} is invalid; allowed: an integer >= 0")
    fleet_data = data.get("fleet")
    if not isinstance(fleet_data, list) or not fleet_data:
        raise TugwarInputError(f"{source}: fleet = {fleet_data!r} is invalid; allowed: a non-empty list of "
                               f"mappings with keys {', '.join(FLEET_KEYS)}")
    fleet, seen = [], set()
    for index, entry in enumerate(fleet_data, start=1):
        here = f"{source}: fleet[{index}]"
        if not isinstance(entry, dict):
            raise TugwarInputError(f"{here}: must be a mapping with keys name, motor, position")
        check_keys(entry, here, FLEET_KEYS, required=("name", "motor", "position"))
        name = entry["name"]
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise TugwarInputError(f"{here}: name = {name!r} is invalid; allowed: a letter followed by letters, "
                                   "digits or '_' (it becomes a topic name)")
        if name in seen:
            raise TugwarInputError(f"{here}: name = {name!r} is used twice; allowed: distinct names")
        seen.add(name)
        here = f"{source}: fleet[{index}] '{name}'"
        motor_path = _resolve_motor(entry["motor"], path, here)
        motor = load_motor(motor_path)
        position = _vector(entry["position"], here, "position")
        goal = None
        if entry.get("goal") is not None:
            goal = _vector(entry["goal"], here, "goal")
            offset = goal - position
            off_axis = np.linalg.norm(offset - (offset @ axis) * axis)
            if off_axis > AXIS_TOLERANCE:
                raise TugwarInputError(
                    f"{here}: goal = {entry['goal']!r} is {off_axis:.3g} m off the motor's swimming line "
                    f"(motors swim along rotation_axis {axis.round(6).tolist()}); allowed: position + s * rotation_axis")
        error = _positive(entry, "fabrication_error", here, default=0.0, allow_zero=True)
        if error >= 1.0:
            raise TugwarInputError(f"{here}: fabrication_error = {error!r} is out of range; allowed: 0 <= error < 1")
        fleet.append(FleetMember(name=name, motor=motor, motor_path=motor_path, position=position, goal=goal,
                                 fabrication_error=error))
    return Lab(path=path, length_scale=length_scale, characteristic_frequency=float(characteristic_frequency),
               reference_field=reference_field, rotation_axis=axis, fleet=tuple(fleet), physical=physical,
               temperature=temperature, seed=seed, description=str(data.get("description", "")))


def default_lab_path() -> Path:
    return config_directory() / "lab.yaml"


def load_lab(path: Path | str | None = None) -> Lab:
    """Read and validate a lab file (default: the shipped ``config/lab.yaml``)."""
    path = default_lab_path() if path in (None, "") else Path(path).expanduser()
    return lab_from_mapping(read_yaml(path, "lab file"), path)


def lab_fleet(lab: Lab, seed: int | None = None):
    """The lab's fleet as the simulator integrates it (:class:`~tugwar_ros.model.fleet.Fleet`)."""
    from tugwar_ros.model.fleet import Fleet

    return Fleet(lab.motors, lab.positions(), axis=lab.rotation_axis, length_scale=lab.length_scale,
                 omega_per_tesla=lab.characteristic_frequency / lab.reference_field,
                 fabrication_errors=[member.fabrication_error for member in lab.fleet],
                 seed=lab.seed if seed is None else seed, temperature=lab.temperature, physical=lab.physical,
                 names=lab.names)


def lab_fleet_model(lab: Lab):
    """What the planner knows of the lab's fleet (:class:`~tugwar_ros.control.FleetModel`)."""
    from tugwar_ros.control import FleetModel

    return FleetModel(names=tuple(lab.names), motors=tuple(lab.motors), length_scale=lab.length_scale,
                      omega_per_tesla=lab.characteristic_frequency / lab.reference_field)
