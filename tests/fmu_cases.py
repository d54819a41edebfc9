"""One open-loop case per FMU (non-default parameters, input signals) and its in-process reference.

The inputs exercise each component beyond its rest state: varying rotor commands, a loss of
effectiveness and wind for the plant; a fault decision and an isolated rotor for the controller;
varying measurements and commands for the detector; a waypoint switch inside the run for the
trajectory; a gust and seeded turbulence for the wind.
"""
from __future__ import annotations

import math

from quadfdi.components import component_class
from quadfdi.components.params import with_values

__all__ = ["N_STEPS", "DT", "CASES", "case", "reference"]

N_STEPS = 300
DT = 0.001
_T = [k * DT for k in range(N_STEPS)]
_HOVER = (0.68 + 4 * 0.009) * 9.81 / 4.0


def _sig(f):
    return [f(t) for t in _T]


def _plant():
    inputs = {f"thrust_cmd[{i}]": _sig(lambda t, i=i: _HOVER * (1.0 + 0.1 * math.sin(
        2 * math.pi * (1.0 + i) * t))) for i in range(1, 5)}
    inputs["alpha[2]"] = _sig(lambda t: min(0.5, 2.0 * t))
    inputs["wind_force[1]"] = _sig(lambda t: 0.2 * math.sin(3.0 * t))
    inputs["wind_moment[3]"] = _sig(lambda t: 1e-3)
    return {"m_body": 0.7, "pos0[3]": -1.5, "n_substeps": 2, "tau_up": 0.02}, inputs


def _state_signals():
    return {
        "eta[1]": _sig(lambda t: 0.02 * math.sin(5.0 * t)),
        "eta[2]": _sig(lambda t: -0.01 * math.cos(4.0 * t)),
        "eta[3]": _sig(lambda t: 0.05 * t),
        "pos[1]": _sig(lambda t: 0.1 * math.sin(t)),
        "pos[3]": _sig(lambda t: -2.0 + 0.05 * math.cos(2.0 * t)),
        "eta_dot[1]": _sig(lambda t: 0.1 * math.cos(5.0 * t)),
        "eta_dot[3]": _sig(lambda t: 0.05),
        "vel[1]": _sig(lambda t: 0.1 * math.cos(t)),
        "vel[3]": _sig(lambda t: -0.1 * math.sin(2.0 * t)),
    }


def _controller():
    inputs = _state_signals()
    inputs.update({
        "pos_ref[1]": _sig(lambda t: 1.0), "pos_ref[3]": _sig(lambda t: -2.0),
        "vel_ref[1]": _sig(lambda t: 0.2), "acc_ref[2]": _sig(lambda t: 0.1),
        "yaw_ref": _sig(lambda t: 0.1),
        "fault": [1 if k >= 150 else 0 for k in range(N_STEPS)],
        "rotor": [2 if k >= 180 else 0 for k in range(N_STEPS)],
    })
    return {"rho_xy": 3.5, "tilt_max_fault": 0.45}, inputs


def _detector():
    inputs = _state_signals()
    inputs.update({f"thrust_cmd[{i}]": _sig(lambda t, i=i: _HOVER * (1.0 + 0.05 * math.sin(
        7.0 * i * t))) for i in range(1, 5)})
    inputs["thrust_cmd[3]"] = _sig(lambda t: _HOVER * (0.3 if t > 0.15 else 1.0))
    return {"threshold1": 0.4, "rho_alpha": 500.0}, inputs


def _sensors():
    inputs = {"true_" + n: v for n, v in _state_signals().items()}
    return {"seed": 11, "latency_pos[1]": 3, "bias_vel[2]": 0.01, "drift_sigma_eta[1]": 0.001,
            "drift_tau_eta[1]": 0.05}, inputs


def _trajectory():
    return {"omega_n": 1.5, "waypoint_time[2]": 0.1, "waypoint_x[2]": 1.0, "yaw": 0.2}, {}


def _wind():
    return {"turbulence_force": 0.3, "turbulence_tau": 0.05, "seed": 7, "gust_start": 0.05,
            "gust_duration": 0.2, "gust_force[1]": 1.0, "gust_moment[3]": 0.01}, {}


CASES = {"plant": _plant, "sensors": _sensors, "controller": _controller,
         "detector": _detector, "trajectory": _trajectory, "wind": _wind}


def case(name: str) -> tuple[dict, dict]:
    """``(parameters, inputs)`` of ``name``'s case: ``{fmi name: value}``, ``{name: [u_k]}``."""
    return CASES[name]()


def _typed(cls, inputs: dict, k: int) -> dict:
    kinds = {v.name: v.type for v in cls.INPUTS}
    return {n: (int(v[k]) if kinds[n] == "Integer" else float(v[k])) for n, v in inputs.items()}


def reference(name: str, parameters: dict, inputs: dict, n_steps: int = N_STEPS,
              dt: float = DT) -> dict:
    """The component run in this process with the FMU protocol of ``fmu_driver.run``."""
    cls = component_class(name)
    c = cls(with_values(cls.default_params(), parameters))
    names = [v.name for v in cls.OUTPUTS]
    series = {n: [] for n in names}

    def record():
        for n, v in zip(names, c.y):
            series[n].append(v)

    for n, v in _typed(cls, inputs, 0).items():
        c.set(n, v)
    c.reset()
    c.update_outputs()
    record()
    for k in range(n_steps):
        for n, v in _typed(cls, inputs, k).items():
            c.set(n, v)
        c.step(k * dt, dt)
        record()
    return series
