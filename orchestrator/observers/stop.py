"""The stop rule of a quadrotor run: the vehicle is lost."""
from __future__ import annotations

import math
from typing import Sequence

from ..master import Observer, RunInfo

__all__ = ["VehicleLost", "STATE_OUTPUTS"]

#: the plant outputs that form the measured state (eq. 31): Euler angles, position, their rates
STATE_OUTPUTS = tuple(f"{b}[{i}]" for b in ("eta", "pos", "eta_dot", "vel") for i in (1, 2, 3))


class VehicleLost(Observer):
    """Stop condition: the plant tilted past ``max_tilt`` (rad, default 90 deg), went below
    ``ground_z`` (m, NED: pos[3] > ground_z) or has a non-finite state."""

    def __init__(self, plant: str = "plant", ground_z: float = 0.0,
                 max_tilt: float = math.pi / 2):
        self.plant = plant
        self.ground_z = ground_z
        self.cos_max = math.cos(max_tilt)
        self._s = None

    def start(self, info: RunInfo) -> None:
        self._s = None
        if self.plant not in info.slave_names:
            return
        where = [info.locate(f"{self.plant}.{n}") for n in STATE_OUTPUTS]
        if any(w is None for w in where):
            return
        self._s = where[0][0]
        self._state = [j for _, j in where]
        self._phi, self._theta, self._z = self._state[0], self._state[1], self._state[5]

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> str | None:
        if self._s is None:
            return None
        o = outputs[self._s]
        total = 0.0
        for j in self._state:
            total += o[j]
        if not math.isfinite(total):
            return f"non-finite plant state at t = {t:.6g} s"
        if o[self._z] > self.ground_z:
            return f"below ground at t = {t:.6g} s ({self.plant}.pos[3] = {o[self._z]:.4g} m > " \
                   f"{self.ground_z:g} m)"
        phi, theta = o[self._phi], o[self._theta]
        if math.cos(phi) * math.cos(theta) < self.cos_max:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta)))))
            return f"tilt {tilt:.1f} deg past the limit at t = {t:.6g} s"
        return None
