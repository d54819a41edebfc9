"""The quadrotor plant: rigid body (eqs. 1-7), rotor thrust limits, loss of effectiveness, motor lag.

State, eq. (31): x = (phi, theta, psi, x, y, z, phi_dot, theta_dot, psi_dot, x_dot, y_dot, z_dot)
plus the four motor thrusts f. The dynamics are pure functions of the state, the input and the
constants of :func:`constants` (as python-control's ``nlsys`` update function):

* :func:`derivative` -- d/dt of the 12 states for the delivered thrusts, the rotors' spin
  momentum and the wind (eqs. 1-7);
* :func:`advance` -- one communication step: fixed-step RK4 (``n_substeps`` per step) with the
  motors' first-order lag solved exactly at the stage times, inputs held over the step;
* :func:`outputs` -- the output vector for a state.

:class:`Plant` is the stateful shell around them. It steps with :func:`advance` compiled
(:mod:`.compiled`: the same operations in C, the same doubles) where the package was built
with a C compiler; the Python here is the reference.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from . import compiled
from .airframe import HUMMINGBIRD, PlantParams, state_vars
from .errors import ParameterError
from .interface import Component, layout, vector
from .rigidbody import YAW_SIGN, BodyConstants, body_constants, body_rates

__all__ = ["Plant", "PlantConstants", "MotorConstants", "constants", "derivative", "advance", "outputs", "IN",
           "OUT"]

_IN = (vector("thrust_cmd", 4, "N", "commanded thrust of rotor {i}", start=0.0)
       + vector("alpha", 4, "1", "loss of effectiveness of rotor {i} (0 healthy, 1 lost)",
                lo=0.0, hi=1.0)
       + vector("wind_force", 3, "N", "wind force, NED component {i}")
       + vector("wind_moment", 3, "N.m", "wind moment, body component {i}"))
_OUT = (state_vars()
        + vector("thrust", 4, "N", "actual thrust of rotor {i}")
        + vector("rotor_speed", 4, "rad/s", "speed of rotor {i}")
        + vector("omega", 3, "rad/s", "body angular velocity {i} (p, q, r)"))
#: index constants of the inputs and outputs
IN, OUT = layout(_IN), layout(_OUT)


class MotorConstants(NamedTuple):
    """The rotors' limits, lag and the integration: what :func:`advance` needs besides the
    body's constants."""

    f_max: float        # N
    tau_up: float       # s
    tau_down: float     # s
    lag: bool           # any motor lag
    k_f: float          # N/(rad/s)^2
    n_substeps: int


class PlantConstants(NamedTuple):
    """The plant's constants: the rigid body's and the motors'."""

    body: BodyConstants
    motors: MotorConstants


def constants(p: PlantParams) -> PlantConstants:
    """The plant's constants for parameters ``p``."""
    return PlantConstants(body_constants(p), MotorConstants(
        p.f_max, p.tau_up, p.tau_down, p.tau_up > 0.0 or p.tau_down > 0.0, p.k_f, p.n_substeps))


def derivative(s, fe, h_rotor: float, wf, wm, c: BodyConstants) -> list:
    """d/dt of the 12 states ``s`` of eq. (31) for delivered thrusts ``fe`` (N), the rotors'
    net spin momentum ``h_rotor`` (kg m^2/s), the wind force ``wf`` (N, NED) and moment ``wm``
    (N m, body).

    Written out in floats with every sine and cosine taken once: the same terms as
    ``rigidbody.body_rates``, ``gyro``, ``hdot_omega``, ``h_times`` and ``body_z_axis`` (a test
    checks the two forms agree).
    """
    phi, theta, psi = s[0], s[1], s[2]
    phid, thetad, psid = s[6], s[7], s[8]
    vx, vy, vz = s[9], s[10], s[11]
    jx, jy, jz = c.jx, c.jy, c.jz
    f1, f2, f3, f4 = fe
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    tt = st / ct
    # body rates, omega = H^-1 eta_dot (eq. 5)
    pr = phid - st * psid
    qr = cp * thetad + sp * ct * psid
    rr = -sp * thetad + cp * ct * psid
    # eq. (3) with tau_eta of eq. (4), P of eq. (4) and f_eta = D_eta + d_eta (body rates)
    wdx = ((f2 + f3 - f1 - f4) * c.l_w - qr * rr * (jz - jy) - qr * h_rotor
           - c.drag_p * pr + wm[0]) / jx
    wdy = ((f1 + f2 - f3 - f4) * c.l_l - pr * rr * (jx - jz) + pr * h_rotor
           - c.drag_q * qr + wm[1]) / jy
    wdz = ((f2 - f1 + f4 - f3) * c.mu - pr * qr * (jy - jx) - c.drag_r * rr + wm[2]) / jz
    # eq. (6): eta_ddot = H_dot omega + H omega_dot
    sb = sp * wdy + cp * wdz
    inv_m = c.inv_m
    thrust = (f1 + f2 + f3 + f4) * inv_m  # u = -thrust, eq. (1)
    return [phid, thetad, psid, vx, vy, vz,
            phid * thetad * tt + thetad * psid / ct + wdx + sb * tt,
            -phid * psid * ct + cp * wdy - sp * wdz,
            phid * thetad / ct + thetad * psid * tt + sb / ct,
            -thrust * (cs * st * cp + ss * sp) + (wf[0] - c.drag_x * vx) * inv_m,
            -thrust * (ss * st * cp - cs * sp) + (wf[1] - c.drag_y * vy) * inv_m,
            -thrust * (ct * cp) + (wf[2] - c.drag_z * vz) * inv_m + c.g]


def _stage(f0, fcmd, kexp, eff, yaw_k):
    """Motor thrusts at a stage time (exact first-order lag), delivered thrusts, momentum;
    ``yaw_k[i]`` is YAW_SIGN[i] * eff[i] * ip_kf, the same for every stage of a step."""
    fe = [0.0, 0.0, 0.0, 0.0]
    h = 0.0
    sqrt = math.sqrt
    for i in (0, 1, 2, 3):
        fi = fcmd[i] + (f0[i] - fcmd[i]) * kexp[i]
        fe[i] = eff[i] * fi
        h -= yaw_k[i] * sqrt(fi)
    return fe, h


_ONES = (1.0, 1.0, 1.0, 1.0)
_CMD, _ALPHA, _WF, _WM = IN.thrust_cmd, IN.alpha, IN.wind_force, IN.wind_moment


def advance(s: list, f: list, u, dt: float, pc: PlantConstants) -> tuple[list, list]:
    """One step of ``dt`` from state ``s`` and motor thrusts ``f`` with the inputs ``u`` held:
    RK4 on eq. (31), the motors' first-order lag solved exactly at each stage time (the command
    is held over the step, so the thrust approaches it monotonically). Returns the new
    ``(s, f)``; commands are clipped to [0, f_max] and alpha to [0, 1] (a damaged rotor delivers
    (1 - alpha) of its thrust, reaction torque and spin momentum)."""
    c, m = pc
    fmax = m.f_max
    fcmd = [min(max(v, 0.0), fmax) for v in u[_CMD:_CMD + 4]]
    eff = [1.0 - min(max(a, 0.0), 1.0) for a in u[_ALPHA:_ALPHA + 4]]
    wf = u[_WF:_WF + 3]
    wm = u[_WM:_WM + 3]
    lag = m.lag
    if not lag:
        f = fcmd
    n = m.n_substeps
    h = dt / n
    hh, h6 = 0.5 * h, h / 6.0
    ip_kf = c.ip_kf
    # the rotors' spin momentum per sqrt(N), eq. (4): the same at every stage
    yaw_k = [YAW_SIGN[i] * eff[i] * ip_kf for i in (0, 1, 2, 3)]
    tau_up, tau_down = m.tau_up, m.tau_down
    exp = math.exp
    for _ in range(n):
        if lag:
            taus = [tau_up if v > fi else tau_down for v, fi in zip(fcmd, f)]
            k_half = [exp(-hh / tau) if tau > 0.0 else 0.0 for tau in taus]
        else:
            k_half = [0.0, 0.0, 0.0, 0.0]
        k_full = [k * k for k in k_half]
        fe0, h0 = _stage(f, fcmd, _ONES, eff, yaw_k)
        fe1, h1 = _stage(f, fcmd, k_half, eff, yaw_k)
        fe2, h2 = _stage(f, fcmd, k_full, eff, yaw_k)
        # RK4 stages, eq. (31)
        k1 = derivative(s, fe0, h0, wf, wm, c)
        k2 = derivative([a + hh * b for a, b in zip(s, k1)], fe1, h1, wf, wm, c)
        k3 = derivative([a + hh * b for a, b in zip(s, k2)], fe1, h1, wf, wm, c)
        k4 = derivative([a + h * b for a, b in zip(s, k3)], fe2, h2, wf, wm, c)
        s = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        f = [v + (fi - v) * k for v, fi, k in zip(fcmd, f, k_full)]
    return s, [min(max(fi, 0.0), fmax) for fi in f]


def outputs(s, f, u, pc: PlantConstants) -> list:
    """The outputs for state ``s``, motor thrusts ``f`` and inputs ``u`` (in ``OUTPUTS`` order):
    the measured state (C = I, eq. 32), delivered thrusts, rotor speeds, body rates."""
    alpha = [min(max(a, 0.0), 1.0) for a in u[IN.alpha:IN.alpha + 4]]
    thrust = [(1.0 - a) * fi for a, fi in zip(alpha, f)]
    speed = [math.sqrt(max(fi, 0.0) / pc.motors.k_f) for fi in f]
    omega = body_rates(s[0], s[1], s[6], s[7], s[8])
    return [*s, *thrust, *speed, *omega]


_OFFSETS = (_CMD, _ALPHA, _WF, _WM)


class Plant(Component):
    """The quadrotor of eqs. (1)-(7) with limited, lagged, possibly damaged rotors.

    Inputs are ``thrust_cmd[1..4]`` (clipped to [0, f_max]), ``alpha[1..4]`` (in [0, 1]; the
    rotor delivers (1 - alpha) of its thrust and of its reaction torque), wind force (NED) and
    wind moment (body). Outputs: the measured state (C = I, eq. 32), actual rotor thrusts, rotor
    speeds and body rates.
    """

    NAME = "plant"
    INPUTS = _IN
    OUTPUTS = _OUT
    # reset(): the state from its initial values, motors at hover thrust m g / 4; outputs():
    # delivered thrust (1 - alpha) f, speed sqrt(f / k_f), body rates H^-1 eta_dot (eq. 5)
    INITIAL_DEPENDENCIES = {
        "eta[i]": ("eta0[i]",), "pos[i]": ("pos0[i]",), "eta_dot[i]": ("eta_dot0[i]",),
        "vel[i]": ("vel0[i]",),
        "thrust[i]": ("alpha[i]", "m_body", "m_rotor", "g"),
        "rotor_speed": ("m_body", "m_rotor", "g", "k_f"),
        "omega[1]": ("eta0[2]", "eta_dot0[1]", "eta_dot0[3]"),
        "omega": ("eta0[1]", "eta0[2]", "eta_dot0[2]", "eta_dot0[3]"),
    }

    @classmethod
    def default_params(cls) -> PlantParams:
        return HUMMINGBIRD

    def validate(self, p: PlantParams) -> None:
        if p.f_max <= p.hover_thrust:
            raise ParameterError("f_max", p.f_max,
                                 f"greater than the hover thrust m g / 4 = {p.hover_thrust:.4g} N",
                                 self.NAME)

    def __init__(self, params: PlantParams | None = None):
        super().__init__(params)
        self.c = constants(self.params)
        self._flat = compiled.plant_constants(self.c)
        self.x = [0.0] * 12
        self.f = [0.0] * 4
        self.reset()

    def reset(self) -> None:
        p = self.params
        self.x = [*p.eta0, *p.pos0, *p.eta_dot0, *p.vel0]
        self.f = [p.hover_thrust] * 4  # the motors start spinning at hover thrust
        self.update_outputs()

    def step(self, t: float, dt: float) -> None:
        if compiled.NATIVE:
            self.x, self.f = compiled.twins.plant_advance(self.x, self.f, self.u, dt,
                                                          self._flat, _OFFSETS)
        else:
            self.x, self.f = advance(self.x, self.f, self.u, dt, self.c)
        self.update_outputs()

    def update_outputs(self) -> None:
        self.y = outputs(self.x, self.f, self.u, self.c)

    def get_state(self) -> dict:
        return {"x": list(self.x), "f": list(self.f), "u": list(self.u)}

    def set_state(self, state: dict) -> None:
        self.x = [float(v) for v in state["x"]]
        self.f = [float(v) for v in state["f"]]
        self.u = [float(v) for v in state["u"]]
        self.update_outputs()
