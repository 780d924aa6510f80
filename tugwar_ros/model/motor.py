"""Motor description: N >= 1 magnetized helices in series on free rotary joints.

All quantities are nondimensional, as in the paper's Sec. II C: lengths in units of a typical
helix radius R, wire radii in units of a typical wire radius r, magnetizations in units of a
typical remanent magnetization M, drag coefficients in units of a typical c_perp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from tugwar_ros.errors import TugwarInputError
from tugwar_ros.validation import Choice, Range

DEFAULT_DRAG_RATIO = 0.5


@dataclass(frozen=True)
class Helix:
    """One magnetized helix of a motor (paper Fig. 2).

    Attributes:
        chirality: helicity index h, +1 right-handed, -1 left-handed.
        pitch_angle: theta, angle between the local tangent and the helix axis, rad, 0 < theta < pi/2.
        turns: number of turns n > 0.
        radius: helix radius R_hat > 0.
        wire_radius: wire cross-section radius r_hat > 0.
        magnetization: remanent magnetization M_hat >= 0.
        drag: perpendicular resistance coefficient c_perp_hat > 0.
    """

    chirality: int
    pitch_angle: float
    turns: float
    magnetization: float
    radius: float = 1.0
    wire_radius: float = 1.0
    drag: float = 1.0


# a numeric helix field's allowed range; nondimensional (Eqs 20-28: lengths in R, torques in the
# reference magnetization).  The bounds keep the coupling matrix alpha (Eq 19) well conditioned in
# doubles: a radius of 1e-300 made it singular.  A motor file, a design and every fabricated
# realization (model/montecarlo.py) are held to these
HELIX_RANGES = {
    "pitch_angle": Range(0.0, math.pi / 2, low_open=True, high_open=True, unit="rad"),
    "turns": Range(1e-3, 1e4),
    "radius": Range(1e-3, 1e3, unit="(in R)"),
    "wire_radius": Range(1e-3, 1e3),
    "magnetization": Range(0.0, 1e6),
    "drag": Range(1e-3, 1e3),
}
CHIRALITY = Choice((1, -1), "+1 (right-handed) or -1 (left-handed)")
DRAG_RATIO = Range(0.0, 1.0, low_open=True)  # rho = c_parallel / c_perp

HELIX_FIELDS = ("chirality", *HELIX_RANGES)
REQUIRED_HELIX_FIELDS = ("chirality", "pitch_angle", "turns", "magnetization")


@dataclass(frozen=True)
class Motor:
    """A multi-helical motor: helices in series, free to rotate relative to each other.

    Attributes:
        name: identifier used in outputs, file names and ROS topic names.
        helices: the helices in series, N >= 1.
        drag_ratio: rho = c_parallel / c_perp, shared by all helices, 0 < rho <= 1.
    """

    name: str
    helices: tuple[Helix, ...]
    drag_ratio: float = DEFAULT_DRAG_RATIO
    description: str = field(default="", compare=False)

    def __post_init__(self):
        object.__setattr__(self, "helices", tuple(self.helices))
        validate_motor(self)

    @property
    def helix_count(self) -> int:
        return len(self.helices)

    def with_helices(self, helices, name: str | None = None) -> Motor:
        return replace(self, helices=tuple(helices), name=self.name if name is None else name)


def validate_motor(motor: Motor) -> None:
    """Raise :class:`TugwarInputError` naming the motor, helix, field, value and allowed range."""
    where = f"motor '{motor.name}'"
    if not isinstance(motor.name, str) or not motor.name.strip():
        raise TugwarInputError(f"motor name {motor.name!r} is invalid; allowed: a non-empty string")
    DRAG_RATIO.check(motor.drag_ratio, where, "drag_ratio")
    if len(motor.helices) == 0:
        raise TugwarInputError(f"{where}: has no helices; allowed: at least one helix")
    for index, helix in enumerate(motor.helices, start=1):
        here = f"{where}, helix {index}"
        CHIRALITY.check(helix.chirality, here, "chirality")
        for name, allowed in HELIX_RANGES.items():
            allowed.check(getattr(helix, name), here, name)
