"""Reference trajectory: waypoints smoothed by a second-order low-pass filter (paper §5.2, Fig. 11).

The filter's target is waypoint i from time ``waypoint_time[i]`` on (the last waypoint whose time
has come); per axis

    p'' = omega_n^2 (target - p) - 2 zeta omega_n p'

with the state at rest at waypoint 1 at t = 0. Between target switches the filter is linear with a
constant input, so it is integrated exactly (the 2x2 transition matrix of the error state
e = p - target); a step that contains a switch is split at the switch time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError
from .interface import Component, Var, layout, vector
from .memo import StepMemo
from .params import param

__all__ = ["TrajectoryParams", "Trajectory", "SQUARE", "MAX_WAYPOINTS", "final_waypoint",
           "waypoints", "OUT"]

#: number of waypoint slots in the parameters
MAX_WAYPOINTS = 8

# a switch time within this (relative to max(1, |t|)) of a step boundary belongs to the boundary:
# master times are k * dt and waypoint times are decimal numbers, so they differ by round-off
_TIME_TOL = 1e-9


@dataclass(frozen=True)
class TrajectoryParams:
    """Waypoints (NED, m), their activation times (s) and the smoothing filter."""

    waypoint_x: tuple = param((0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0), "m",
                              "waypoint north coordinate x_i, NED", -1e4, 1e4)
    waypoint_y: tuple = param((0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0), "m",
                              "waypoint east coordinate y_i, NED", -1e4, 1e4)
    waypoint_z: tuple = param((-2.0, -2.0, -2.0, -2.0, -2.0, -2.0, -2.0, -2.0), "m",
                              "waypoint down coordinate z_i, NED (negative is up)", -1e4, 1e4)
    waypoint_time: tuple = param((0.0, 1.0, 5.0, 9.0, 13.0, 13.0, 13.0, 13.0), "s",
                                 "time from which waypoint i is the target", 0.0, 1e6)
    n_waypoints: int = param(5, "", "number of waypoints used (the first n)", 1, MAX_WAYPOINTS,
                             type="Integer")
    omega_n: float = param(1.2, "rad/s", "natural frequency of the smoothing filter", 0.0, 1e3,
                           lo_open=True)
    zeta: float = param(1.0, "1", "damping ratio of the smoothing filter", 0.0, 100.0,
                        lo_open=True)
    yaw: float = param(0.0, "rad", "yaw reference psi_ref", -math.pi, math.pi)


#: the default course: a 2 m square at 2 m altitude, flown in 13 s, then a hover at the start
SQUARE = TrajectoryParams()


def waypoints(p: TrajectoryParams) -> list[tuple[float, float, float, float]]:
    """The used waypoints as ``(time s, x m, y m, z m)``, in order."""
    n = p.n_waypoints
    return [(p.waypoint_time[i], p.waypoint_x[i], p.waypoint_y[i], p.waypoint_z[i])
            for i in range(n)]


def final_waypoint(p: TrajectoryParams) -> tuple[float, float, float]:
    """The last used waypoint ``(x, y, z)``, m, NED: where the course ends in a hover."""
    i = p.n_waypoints - 1
    return (p.waypoint_x[i], p.waypoint_y[i], p.waypoint_z[i])


def _transition(wn: float, zeta: float, h: float) -> tuple[float, float, float, float]:
    """exp(A h) for A = [[0, 1], [-wn^2, -2 zeta wn]], as (a11, a12, a21, a22)."""
    zw = zeta * wn
    e = math.exp(-zw * h)
    if abs(zeta - 1.0) < 1e-8:  # critically damped (the default)
        return (e * (1.0 + wn * h), e * h, -e * wn * wn * h, e * (1.0 - wn * h))
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        c, s = math.cos(wd * h), math.sin(wd * h)
    else:
        wd = wn * math.sqrt(zeta * zeta - 1.0)
        c, s = math.cosh(wd * h), math.sinh(wd * h)
    return (e * (c + zw / wd * s), e * s / wd, -e * wn * wn / wd * s, e * (c - zw / wd * s))


_OUT = (vector("pos_ref", 3, "m", "reference position, NED component {i}")
        + vector("vel_ref", 3, "m/s", "reference velocity, NED component {i}")
        + vector("acc_ref", 3, "m/s2", "reference acceleration, NED component {i}")
        + (Var("yaw_ref", "rad", "reference yaw angle psi_ref"),
           Var("waypoint", "", "index of the current target waypoint (1-based)", "Integer", 1)))
#: index constants of the outputs
OUT = layout(_OUT)


class Trajectory(Component):
    """Smoothed waypoint reference; no inputs.

    Outputs: ``pos_ref[1..3]`` (m), ``vel_ref[1..3]`` (m/s), ``acc_ref[1..3]`` (m/s2, computed with
    the target active at the output time), ``yaw_ref`` (rad) and ``waypoint`` (1-based index of
    the current target). After ``step(t, dt)`` they belong to t + dt.
    """

    NAME = "trajectory"
    INPUTS: tuple = ()
    OUTPUTS = _OUT
    # reset(): at rest on waypoint 1, the target the one active at t = 0
    INITIAL_DEPENDENCIES = {
        "pos_ref[1]": ("waypoint_x[1]",), "pos_ref[2]": ("waypoint_y[1]",),
        "pos_ref[3]": ("waypoint_z[1]",),
        "vel_ref": (),
        "acc_ref[1]": ("waypoint_x", "waypoint_time", "n_waypoints", "omega_n"),
        "acc_ref[2]": ("waypoint_y", "waypoint_time", "n_waypoints", "omega_n"),
        "acc_ref[3]": ("waypoint_z", "waypoint_time", "n_waypoints", "omega_n"),
        "yaw_ref": ("yaw",),
        "waypoint": ("waypoint_time", "n_waypoints"),
    }

    @classmethod
    def default_params(cls) -> TrajectoryParams:
        return SQUARE

    def validate(self, p: TrajectoryParams) -> None:
        times = p.waypoint_time[:p.n_waypoints]
        for i in range(1, len(times)):
            if times[i] < times[i - 1]:
                raise ParameterError(f"waypoint_time[{i + 1}]", times[i],
                                     f"at or after waypoint_time[{i}] = {times[i - 1]:g} s "
                                     "(times must not decrease)", self.NAME)

    def __init__(self, params: TrajectoryParams | None = None):
        super().__init__(params)
        p = self.params
        self._wp = [(p.waypoint_x[i], p.waypoint_y[i], p.waypoint_z[i])
                    for i in range(p.n_waypoints)]
        self._times = list(p.waypoint_time[:p.n_waypoints])
        self._wn2 = p.omega_n * p.omega_n
        self._c = 2.0 * p.zeta * p.omega_n
        self._phi = StepMemo()  # per interval h: exp(A h) (_transition)
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.target = 0
        self.reset()

    @property
    def final_waypoint(self) -> tuple[float, float, float]:
        """The last used waypoint ``(x, y, z)``, m, NED."""
        return self._wp[-1]

    def _target_at(self, t: float, first: int = 0) -> int:
        """0-based index of the waypoint that is the target at time t, s; ``first``: one known
        to be at or before it (the times do not decrease, so the scan may start there)."""
        tol = _TIME_TOL * max(1.0, abs(t))
        i = first
        times = self._times
        for j in range(first + 1, len(times)):
            if times[j] <= t + tol:
                i = j
            else:
                break
        return i

    def reset(self) -> None:
        self.pos = list(self._wp[0])
        self.vel = [0.0, 0.0, 0.0]
        self.target = self._target_at(0.0)
        self._target_time = None  # the time self.target was found for by step (None: none)
        self.update_outputs()

    def _advance(self, h: float, target: tuple[float, float, float]) -> None:
        p = self.params
        a11, a12, a21, a22 = self._phi.of(h, lambda h: _transition(p.omega_n, p.zeta, h))
        pos, vel = self.pos, self.vel
        for i in range(3):
            e = pos[i] - target[i]
            v = vel[i]
            pos[i] = target[i] + a11 * e + a12 * v
            vel[i] = a21 * e + a22 * v

    def step(self, t: float, dt: float) -> None:
        t_end = t + dt
        tol = _TIME_TOL * max(1.0, abs(t_end))
        start = t
        # the target at t is the one the last step found for its end, when that was t
        target = self.target if t == self._target_time else self._target_at(t)
        # split the step at every switch strictly inside (t, t + dt)
        for j in range(target + 1, len(self._times)):
            ts = self._times[j]
            if ts >= t_end - tol:
                break
            if ts > start:
                self._advance(ts - start, self._wp[target])
                start = ts
            target = j
        self._advance(t_end - start if start != t else dt, self._wp[target])
        self.target = self._target_at(t_end, target)
        self._target_time = t_end
        self.update_outputs()

    def update_outputs(self) -> None:
        tgt = self._wp[self.target]
        pos, vel = self.pos, self.vel
        wn2, c = self._wn2, self._c
        acc = [wn2 * (tgt[i] - pos[i]) - c * vel[i] for i in range(3)]
        self.y = [*pos, *vel, *acc, self.params.yaw, self.target + 1]

    def get_state(self) -> dict:
        return {"pos": list(self.pos), "vel": list(self.vel), "target": self.target}

    def set_state(self, state: dict) -> None:
        self.pos = [float(v) for v in state["pos"]]
        self.vel = [float(v) for v in state["vel"]]
        self.target = int(state["target"])
        self._target_time = None
        self.update_outputs()
