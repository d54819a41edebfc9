"""Wind disturbance: a mean force and moment, a 1-cosine gust, optional seeded turbulence.

The paper's f_w (eq. 1, NED force) and d_eta (eq. 3, body moment) as outputs:

    wind_force(t)  = force_mean  + g(t) gust_force  + n(t)
    wind_moment(t) = moment_mean + g(t) gust_moment
    g(t) = (1 - cos(2 pi (t - t0) / T)) / 2  for t0 <= t <= t0 + T, else 0

so a gust rises from 0 to its full amplitude at t0 + T/2 and back to 0 at t0 + T (the green blocks
of the paper's Fig. 10). n(t) is a first-order Gauss-Markov process per axis with standard
deviation ``turbulence_force`` and correlation time ``turbulence_tau``, sampled exactly
(n_{k+1} = a n_k + sigma sqrt(1 - a^2) w_k, a = exp(-dt / tau)) from ``random.Random(seed)``.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

from .interface import Component, layout, vector
from .memo import StepMemo
from .params import param

__all__ = ["WindParams", "Wind", "CALM", "gust_shape", "OUT"]


@dataclass(frozen=True)
class WindParams:
    """Mean wind, one 1-cosine gust and Gauss-Markov turbulence; all zero by default (calm)."""

    force_mean: tuple = param((0.0, 0.0, 0.0), "N", "mean wind force f_w, NED", -100.0, 100.0)
    moment_mean: tuple = param((0.0, 0.0, 0.0), "N.m", "mean wind moment d_eta, body",
                               -10.0, 10.0)
    gust_force: tuple = param((0.0, 0.0, 0.0), "N", "gust force amplitude, NED", -100.0, 100.0)
    gust_moment: tuple = param((0.0, 0.0, 0.0), "N.m", "gust moment amplitude, body",
                               -10.0, 10.0)
    gust_start: float = param(0.0, "s", "gust start time t0", 0.0, 1e6)
    gust_duration: float = param(0.0, "s", "gust duration T (0: no gust)", 0.0, 1e6)
    turbulence_force: float = param(0.0, "N", "standard deviation of the turbulence force per axis",
                                    0.0, 100.0)
    turbulence_tau: float = param(1.0, "s", "correlation time of the turbulence", 0.0, 1e6,
                                  lo_open=True)
    seed: int = param(0, "", "seed of the turbulence generator", 0, 2**31 - 1, type="Integer")


CALM = WindParams()


def gust_shape(t: float, start: float, duration: float) -> float:
    """The 1-cosine gust factor g(t) in [0, 1]; 0 outside [start, start + duration]."""
    if duration <= 0.0 or t < start or t > start + duration:
        return 0.0
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - start) / duration))


_OUT = (vector("wind_force", 3, "N", "wind force, NED component {i}")
        + vector("wind_moment", 3, "N.m", "wind moment, body component {i}"))
#: index constants of the outputs
OUT = layout(_OUT)


class Wind(Component):
    """Wind force (NED, N) and moment (body, N.m) as functions of time; no inputs.

    After ``step(t, dt)`` the outputs belong to t + dt; after ``reset()`` to t = 0.
    """

    NAME = "wind"
    INPUTS: tuple = ()
    OUTPUTS = _OUT
    # reset(): t = 0, where no gust has begun (g(0) = 0), turbulence drawn from the seed
    INITIAL_DEPENDENCIES = {
        "wind_force[i]": ("force_mean[i]", "turbulence_force", "seed"),
        "wind_moment[i]": ("moment_mean[i]",),
    }

    @classmethod
    def default_params(cls) -> WindParams:
        return CALM

    def __init__(self, params: WindParams | None = None):
        super().__init__(params)
        self.time = 0.0
        self.turb = [0.0, 0.0, 0.0]
        self._rng = random.Random(self.params.seed)
        self._per_dt = StepMemo()  # per step size: the turbulence's factors
        self.reset()

    def reset(self) -> None:
        p = self.params
        self.time = 0.0
        self._rng = random.Random(p.seed)
        sigma = p.turbulence_force
        # start in the stationary distribution so the statistics do not depend on time
        self.turb = [sigma * self._rng.gauss(0.0, 1.0) for _ in range(3)] if sigma > 0.0 \
            else [0.0, 0.0, 0.0]
        self.update_outputs()

    def step(self, t: float, dt: float) -> None:
        p = self.params
        sigma = p.turbulence_force
        if sigma > 0.0:
            a, b = self._per_dt.of(dt, self._turbulence_factors)
            gauss = self._rng.gauss
            self.turb = [a * n + b * gauss(0.0, 1.0) for n in self.turb]
        self.time = t + dt
        self.update_outputs()

    def _turbulence_factors(self, dt: float) -> tuple[float, float]:
        """The turbulence's a = exp(-dt / tau) and its innovation factor sigma sqrt(1 - a^2)."""
        p = self.params
        a = math.exp(-dt / p.turbulence_tau)
        return a, p.turbulence_force * math.sqrt(1.0 - a * a)

    def update_outputs(self) -> None:
        p = self.params
        g = gust_shape(self.time, p.gust_start, p.gust_duration)
        fm, gf, n = p.force_mean, p.gust_force, self.turb
        mm, gm = p.moment_mean, p.gust_moment
        self.y = [fm[0] + g * gf[0] + n[0], fm[1] + g * gf[1] + n[1], fm[2] + g * gf[2] + n[2],
                  mm[0] + g * gm[0], mm[1] + g * gm[1], mm[2] + g * gm[2]]

    def get_state(self) -> dict:
        version, internal, gauss_next = self._rng.getstate()
        return {"time": self.time, "turb": list(self.turb),
                "rng": [version, list(internal), gauss_next]}

    def set_state(self, state: dict) -> None:
        self.time = float(state["time"])
        self.turb = [float(v) for v in state["turb"]]
        version, internal, gauss_next = state["rng"]
        self._rng.setstate((int(version), tuple(int(v) for v in internal), gauss_next))
        self.update_outputs()
