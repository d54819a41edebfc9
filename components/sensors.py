"""The sensors: the measured state the controller and the detector see, from the plant's true one.

Inputs ``true_eta[1..3]``, ``true_pos[1..3]``, ``true_eta_dot[1..3]``, ``true_vel[1..3]`` (the
plant's state); outputs the measured state under the names the controller's and the detector's
inputs have, ``eta[1..3]``, ``pos[1..3]``, ``eta_dot[1..3]``, ``vel[1..3]``. Per channel c of the
12 states of eq. (31) (Euler angles, position, Euler rates, velocity):

    measured_c(t_k+1) = truth_c(t_k - L_c dt) + b_c + d_c(t_k) + sigma_c w_c,k

with ``b_c`` a constant bias, ``d_c`` an optional first-order Gauss-Markov drift of the bias
(stationary standard deviation ``drift_sigma``, correlation time ``drift_tau``; sampled exactly,
d_k+1 = a d_k + s sqrt(1 - a^2) v_k, a = exp(-dt / tau)), ``w`` and ``v`` independent standard
normal samples, and ``L_c`` a latency in whole communication steps. Every standard deviation is
multiplied by ``scale`` (0 switches the noise off; a campaign varies it). As any component
between two others in a Jacobi co-simulation, the sensor adds one communication step: its output
after the step from t_k is its measurement of the truth at t_k, so the total delay from the
plant to a consumer is (1 + L_c) steps.

Each channel has its own random stream (``random.Random`` seeded from ``seed`` and the channel),
so changing one channel's noise leaves the others' realizations unchanged; the generators'
states are part of the component state (an FMU saved and restored goes on with the same draws).

Profiles (:data:`PROFILES`, the parameter sets ``ssp/sensors_<name>.ssv``): ``ideal`` (no
noise, no latency), ``mocap`` (indoor motion capture plus a gyro: sigma 2 mrad on the angles,
1 mm on the position, 0.01 rad/s on the Euler rates, 0.01 m/s on the velocity; the default) and
``outdoor`` (GNSS plus IMU and an estimator: 0.3 m horizontal and 0.5 m vertical position,
0.05 m/s velocity, 5 mrad attitude, 0.02 rad/s rates).
"""
from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass

from . import compiled
from .airframe import state_vars
from .interface import Component, layout
from .memo import StepMemo
from .params import param

__all__ = ["SensorParams", "Sensors", "IDEAL", "MOCAP", "OUTDOOR", "PROFILES", "GROUPS",
           "channel_sigmas", "IN", "OUT"]

#: the four groups of three channels, in the order of the state, and their units
GROUPS = (("eta", "rad"), ("pos", "m"), ("eta_dot", "rad/s"), ("vel", "m/s"))
_SEED_STRIDE = 1_000_003  # channel streams: seed * stride + channel (distinct for every pair)


_Z = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SensorParams:
    """Noise, bias, bias drift and latency per channel; all zero (ideal) by default."""

    sigma_eta: tuple = param(_Z, "rad", "white noise standard deviation, Euler angles", 0.0, 1.0)
    sigma_pos: tuple = param(_Z, "m", "white noise standard deviation, position", 0.0, 100.0)
    sigma_eta_dot: tuple = param(_Z, "rad/s", "white noise standard deviation, Euler rates",
                                0.0, 10.0)
    sigma_vel: tuple = param(_Z, "m/s", "white noise standard deviation, velocity", 0.0, 10.0)
    bias_eta: tuple = param(_Z, "rad", "constant bias, Euler angles", -1.0, 1.0)
    bias_pos: tuple = param(_Z, "m", "constant bias, position", -100.0, 100.0)
    bias_eta_dot: tuple = param(_Z, "rad/s", "constant bias, Euler rates", -10.0, 10.0)
    bias_vel: tuple = param(_Z, "m/s", "constant bias, velocity", -10.0, 10.0)
    drift_sigma_eta: tuple = param(_Z, "rad", "bias drift standard deviation, Euler angles",
                                  0.0, 1.0)
    drift_sigma_pos: tuple = param(_Z, "m", "bias drift standard deviation, position", 0.0, 100.0)
    drift_sigma_eta_dot: tuple = param(_Z, "rad/s", "bias drift standard deviation, Euler rates",
                                      0.0, 10.0)
    drift_sigma_vel: tuple = param(_Z, "m/s", "bias drift standard deviation, velocity", 0.0,
                                  10.0)
    drift_tau_eta: tuple = param((1.0,) * 3, "s", "bias drift correlation time, Euler angles",
                                0.0, 1e6, lo_open=True)
    drift_tau_pos: tuple = param((1.0,) * 3, "s", "bias drift correlation time, position", 0.0,
                                1e6, lo_open=True)
    drift_tau_eta_dot: tuple = param((1.0,) * 3, "s", "bias drift correlation time, Euler rates",
                                    0.0, 1e6, lo_open=True)
    drift_tau_vel: tuple = param((1.0,) * 3, "s", "bias drift correlation time, velocity", 0.0,
                                1e6, lo_open=True)
    latency_eta: tuple = param((0,) * 3, "", "latency of the Euler angles, communication steps",
                              0, 1000, type="Integer")
    latency_pos: tuple = param((0,) * 3, "", "latency of the position, communication steps", 0,
                              1000, type="Integer")
    latency_eta_dot: tuple = param((0,) * 3, "", "latency of the Euler rates, communication steps",
                                  0, 1000, type="Integer")
    latency_vel: tuple = param((0,) * 3, "", "latency of the velocity, communication steps", 0,
                              1000, type="Integer")
    latency: int = param(0, "", "latency of every channel, communication steps (added to the "
                         "channel's own)", 0, 1000, type="Integer")
    scale: float = param(1.0, "1", "factor on every standard deviation (white and drift)", 0.0,
                         1000.0)
    seed: int = param(0, "", "seed of the noise generators", 0, 2**31 - 1, type="Integer")


#: no noise, no bias, no latency: the plant's state as it is (one communication step later)
IDEAL = SensorParams()
#: indoor motion capture plus a gyro
MOCAP = dataclasses.replace(IDEAL, sigma_eta=(0.002,) * 3, sigma_pos=(0.001,) * 3,
                            sigma_eta_dot=(0.01,) * 3, sigma_vel=(0.01,) * 3)
#: GNSS plus an IMU and an estimator
OUTDOOR = dataclasses.replace(IDEAL, sigma_eta=(0.005,) * 3, sigma_pos=(0.3, 0.3, 0.5),
                              sigma_eta_dot=(0.02,) * 3, sigma_vel=(0.05,) * 3)
#: the profiles, by name: the parameter sets ``ssp/sensors_<name>.ssv``
PROFILES = {"ideal": IDEAL, "mocap": MOCAP, "outdoor": OUTDOOR}

# FMI 2.0 names are unique within a model: the truth comes in as true_eta[1..3], ..., and the
# measurement goes out under the names its consumers' inputs have, eta[1..3], ...
_IN = state_vars("true", prefix="true_")
_OUT = state_vars("measured")
#: index constants of the inputs and outputs
IN, OUT = layout(_IN), layout(_OUT)


def _channels(p: SensorParams, kind: str) -> list:
    """The 12 per-channel values of ``kind`` (sigma, bias, drift_sigma, drift_tau, latency)."""
    return [v for group, _ in GROUPS for v in getattr(p, f"{kind}_{group}")]


def channel_sigmas(p: SensorParams) -> list[float]:
    """The white-noise standard deviation of each of the 12 channels, ``scale`` applied."""
    return [p.scale * s for s in _channels(p, "sigma")]


class Sensors(Component):
    """See the module docstring. Inputs at t (the truth) give the measurement output after the
    step."""

    NAME = "sensors"
    INPUTS = _IN
    OUTPUTS = _OUT
    PROFILES = PROFILES
    # before the first step: the truth plus the bias and the drift's first draw
    INITIAL_DEPENDENCIES = {f"{g}[i]": (f"true_{g}[i]", f"bias_{g}[i]", f"drift_sigma_{g}[i]",
                                        "scale", "seed") for g, _ in GROUPS}

    @classmethod
    def default_params(cls) -> SensorParams:
        return MOCAP

    def __init__(self, params: SensorParams | None = None):
        super().__init__(params)
        p = self.params
        self._sigma = channel_sigmas(p)
        self._bias = [float(b) for b in _channels(p, "bias")]
        self._drift_sigma = [p.scale * s for s in _channels(p, "drift_sigma")]
        self._drift_tau = _channels(p, "drift_tau")
        self._latency = [int(n) + p.latency for n in _channels(p, "latency")]
        self._per_dt = StepMemo()  # per step size: the drift's a and innovation factor
        self.reset()

    def reset(self) -> None:
        p = self.params
        self._rngs = [random.Random(p.seed * _SEED_STRIDE + c) for c in range(12)]
        # the drift starts in its stationary distribution (its first draw of each stream)
        self.drift = [s * rng.gauss(0.0, 1.0) if s > 0.0 else 0.0
                      for s, rng in zip(self._drift_sigma, self._rngs)]
        self._stepped = False
        self.update_outputs()

    def update_outputs(self) -> None:
        """Before the first step (initialization) the measurement is the truth plus the biases,
        without noise (the loop starts from a consistent state), and the latency buffers hold
        the initial truth: per channel the last (latency + 1) true values, the newest last."""
        if not self._stepped:
            self.history = [[self.u[c]] * (n + 1) for c, n in enumerate(self._latency)]
            self.y = [v + b + d for v, b, d in zip(self.u, self._bias, self.drift)]

    def step(self, t: float, dt: float) -> None:
        self._stepped = True
        self._a, self._drift_k = self._per_dt.of(dt, self._drift_factors)
        if compiled.NATIVE and compiled.GAUSS_AGREES:  # the same loop in C (_native.c)
            compiled.twins.sensors_step(self.u, self.y, self.drift, self.history, self._rngs,
                                        self._drift_sigma, self._a, self._drift_k,
                                        self._sigma, self._bias)
            return
        y, u, drift = self.y, self.u, self.drift
        for c, h, rng, s, a, k, sigma, b in zip(range(12), self.history, self._rngs,
                                                self._drift_sigma, self._a, self._drift_k,
                                                self._sigma, self._bias):
            h.append(u[c])
            del h[0]
            if s > 0.0:  # d_k+1 = a d_k + s sqrt(1 - a^2) v_k
                drift[c] = a * drift[c] + k * rng.gauss(0.0, 1.0)
            noise = sigma * rng.gauss(0.0, 1.0) if sigma > 0.0 else 0.0
            y[c] = h[0] + b + drift[c] + noise

    def _drift_factors(self, dt: float) -> tuple[list, list]:
        """Per channel the drift's a = exp(-dt / tau) and its innovation factor
        s sqrt(1 - a^2), as the product is evaluated."""
        a = [math.exp(-dt / tau) for tau in self._drift_tau]
        return a, [s * math.sqrt(1.0 - v * v) for s, v in zip(self._drift_sigma, a)]

    def get_state(self) -> dict:
        return {"u": list(self.u), "y": list(self.y), "drift": list(self.drift),
                "history": [list(h) for h in self.history],
                "stepped": self._stepped,
                "rngs": [[v, list(internal), g] for v, internal, g in
                         (r.getstate() for r in self._rngs)]}

    def set_state(self, state: dict) -> None:
        self.u = [float(v) for v in state["u"]]
        self.y = [float(v) for v in state["y"]]
        self.drift = [float(v) for v in state["drift"]]
        self.history = [[float(v) for v in h] for h in state["history"]]
        self._stepped = bool(state["stepped"])
        for r, (version, internal, g) in zip(self._rngs, state["rngs"]):
            r.setstate((int(version), tuple(int(v) for v in internal), g))
