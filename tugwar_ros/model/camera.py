"""A microscope camera watching the fleet: what a real lab measures instead of the true poses (no ROS).

A real lab sees its swimmers through a camera: frames come at a fixed ``frame_rate``, each
position carries tracking noise, and a frame reaches the controller ``latency`` seconds after it
was exposed.  :class:`Camera` models exactly that, seeded, for the swimmer simulator (which
publishes the frames on ``swimmers/poses`` and the truth on ``swimmers/true_poses``) and for the
control benchmark, which drives the planner without DDS.

A frame is stamped with its exposure time (as a camera driver stamps the image), so a controller
that reads the stamp knows how old its measurement is.  Exposures lie on the grid k / frame_rate;
the simulator steps in its own step size, so an exposure is taken at the first step at or after
its grid time and stamped with that step's time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    """The camera of a lab file's ``camera:`` block, SI units.

    Attributes:
        frame_rate: frames per second, Hz (> 0).
        position_noise: standard deviation of the tracking error on each axis, m (>= 0).
        latency: time from exposure to delivery, s (>= 0).
    """

    frame_rate: float
    position_noise: float = 0.0
    latency: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.frame_rate) and self.frame_rate > 0):
            raise ValueError(f"frame_rate = {self.frame_rate!r}; allowed: a finite number > 0 (Hz)")
        if not (math.isfinite(self.position_noise) and self.position_noise >= 0):
            raise ValueError(f"position_noise = {self.position_noise!r}; allowed: a finite number >= 0 (m)")
        if not (math.isfinite(self.latency) and self.latency >= 0):
            raise ValueError(f"latency = {self.latency!r}; allowed: a finite number >= 0 (s)")

    @property
    def frame_period(self) -> float:
        return 1.0 / self.frame_rate


@dataclass(frozen=True)
class Frame:
    """One delivered frame: exposure ``stamp`` (s) and the measured ``positions`` (M, 3), m."""

    stamp: float
    positions: np.ndarray


class Camera:
    """Frames of the fleet at ``spec.frame_rate`` with Gaussian noise, delivered ``spec.latency`` late.

    Use: every simulation step call :meth:`observe` with the step's time and the true positions;
    it exposes a frame when one is due and returns the frames whose delivery time has come, oldest
    first.  :meth:`reset` starts over (same seed: the same noise sequence).
    """

    def __init__(self, spec: CameraSpec, seed: int = 0):
        self.spec = spec
        self.seed = int(seed)
        self.reset()

    def reset(self, start: float = 0.0) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.next_exposure = float(start)  # grid time of the next exposure, s
        self.pending: deque[Frame] = deque()

    def observe(self, time: float, true_positions: np.ndarray) -> list[Frame]:
        """Expose a frame if one is due at ``time`` (s); return the frames delivered by ``time``."""
        true_positions = np.asarray(true_positions, dtype=float)
        if time < self.next_exposure - self.spec.frame_period:  # time went back (sim-time reset)
            self.reset(time)
        if time >= self.next_exposure - 1e-12:
            noise = self.rng.standard_normal(true_positions.shape) * self.spec.position_noise
            self.pending.append(Frame(stamp=float(time), positions=true_positions + noise))
            # the next grid time after this one; a long step skips frames rather than bunching them
            periods = math.floor((time - self.next_exposure) / self.spec.frame_period + 1e-9) + 1
            self.next_exposure += periods * self.spec.frame_period
        delivered = []
        while self.pending and self.pending[0].stamp + self.spec.latency <= time + 1e-12:
            delivered.append(self.pending.popleft())
        return delivered
