"""The quadrotor plant: rigid body (eqs. 1-7), rotor thrust limits, loss of effectiveness, motor lag.

State, eq. (31): x = (phi, theta, psi, x, y, z, phi_dot, theta_dot, psi_dot, x_dot, y_dot, z_dot)
plus the four motor thrusts. Integrated with fixed-step RK4, ``n_substeps`` steps per
communication step; inputs are held over the step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .base import Component, ParameterError, param, vector
from .rigidbody import YAW_SIGN, body_rates, body_z_axis, gyro, h_times, hdot_omega

__all__ = ["PlantParams", "Plant", "HUMMINGBIRD", "STATE_NAMES", "ModelParams"]

STATE_NAMES = ("phi", "theta", "psi", "x", "y", "z",
               "phi_dot", "theta_dot", "psi_dot", "x_dot", "y_dot", "z_dot")


@dataclass(frozen=True)
class PlantParams:
    """Airframe and simulation parameters; defaults: ``shared/reference/airframe.md``."""

    m_body: float = param(0.68, "kg", "body mass without rotors", 0.0, None, lo_open=True)
    m_rotor: float = param(0.009, "kg", "mass of one rotor, m_p", 0.0)
    I_body_x: float = param(0.007, "kg.m2", "body inertia about x without rotors", 0.0, lo_open=True)
    I_body_y: float = param(0.007, "kg.m2", "body inertia about y without rotors", 0.0, lo_open=True)
    I_body_z: float = param(0.012, "kg.m2", "body inertia about z without rotors", 0.0, lo_open=True)
    I_rotor: float = param(7.67e-6, "kg.m2", "propeller inertia about its spin axis, I_p", 0.0)
    l_w: float = param(0.1202, "m", "lateral rotor offset from the centre, l_w", 0.0, lo_open=True)
    l_l: float = param(0.1202, "m", "longitudinal rotor offset from the centre, l_l", 0.0,
                       lo_open=True)
    k_f: float = param(8.54858e-6, "N/(rad/s)2", "thrust coefficient, f = k_f Omega^2", 0.0,
                       lo_open=True)
    mu: float = param(0.016, "m", "torque-to-thrust ratio of a rotor, mu", 0.0)
    f_max: float = param(6.0, "N", "largest thrust of one rotor", 0.0, lo_open=True)
    tau_up: float = param(0.0125, "s", "motor time constant, thrust rising (0: no lag)", 0.0)
    tau_down: float = param(0.025, "s", "motor time constant, thrust falling (0: no lag)", 0.0)
    drag_x: float = param(0.146, "N.s/m", "translational drag, delta_x", 0.0)
    drag_y: float = param(0.146, "N.s/m", "translational drag, delta_y", 0.0)
    drag_z: float = param(0.146, "N.s/m", "translational drag, delta_z", 0.0)
    drag_p: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body x", 0.0)
    drag_q: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body y", 0.0)
    drag_r: float = param(2.75e-3, "N.m.s/rad", "rotational damping about body z (yaw)", 0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration", 0.0)
    eta0: tuple = param((0.0, 0.0, 0.0), "rad", "initial Euler angles (phi, theta, psi)",
                        -math.pi, math.pi)
    pos0: tuple = param((0.0, 0.0, -2.0), "m", "initial position, NED", -1e4, 1e4)
    eta_dot0: tuple = param((0.0, 0.0, 0.0), "rad/s", "initial Euler rates", -100.0, 100.0)
    vel0: tuple = param((0.0, 0.0, 0.0), "m/s", "initial velocity, NED", -100.0, 100.0)
    n_substeps: int = param(1, "", "RK4 steps per communication step", 1, 1000, type="Integer")

    @property
    def mass(self) -> float:
        """Total mass m, kg."""
        return self.m_body + 4.0 * self.m_rotor

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Total diagonal inertia J, kg m^2: body + rotor point masses + rotor spin inertia."""
        mp, lw, ll = self.m_rotor, self.l_w, self.l_l
        return (self.I_body_x + 4.0 * mp * lw * lw,
                self.I_body_y + 4.0 * mp * ll * ll,
                self.I_body_z + 4.0 * mp * (lw * lw + ll * ll) + 4.0 * self.I_rotor)

    @property
    def hover_thrust(self) -> float:
        """Thrust of one rotor in hover, N."""
        return self.mass * self.g / 4.0

    @property
    def omega_max(self) -> float:
        """Rotor speed at f_max, rad/s."""
        return math.sqrt(self.f_max / self.k_f)


HUMMINGBIRD = PlantParams()
_J = HUMMINGBIRD.inertia


@dataclass(frozen=True)
class ModelParams:
    """The airframe as the controller and the detector model it (defaults: the plant's), the
    first fields of their parameter sets."""

    mass: float = param(HUMMINGBIRD.mass, "kg", "total mass m", 0.0, lo_open=True)
    J_x: float = param(_J[0], "kg.m2", "total inertia about body x", 0.0, lo_open=True)
    J_y: float = param(_J[1], "kg.m2", "total inertia about body y", 0.0, lo_open=True)
    J_z: float = param(_J[2], "kg.m2", "total inertia about body z", 0.0, lo_open=True)
    l_w: float = param(HUMMINGBIRD.l_w, "m", "lateral rotor offset l_w", 0.0, lo_open=True)
    l_l: float = param(HUMMINGBIRD.l_l, "m", "longitudinal rotor offset l_l", 0.0, lo_open=True)
    mu: float = param(HUMMINGBIRD.mu, "m", "torque-to-thrust ratio mu", 0.0, lo_open=True)
    f_max: float = param(HUMMINGBIRD.f_max, "N", "largest thrust of one rotor", 0.0, lo_open=True)
    k_f: float = param(HUMMINGBIRD.k_f, "N/(rad/s)2", "thrust coefficient", 0.0, lo_open=True)
    I_rotor: float = param(HUMMINGBIRD.I_rotor, "kg.m2", "propeller spin inertia", 0.0)
    g: float = param(HUMMINGBIRD.g, "m/s2", "gravitational acceleration", 0.0)
    drag_xy: float = param(HUMMINGBIRD.drag_x, "N.s/m", "translational drag, horizontal", 0.0)
    drag_z: float = param(HUMMINGBIRD.drag_z, "N.s/m", "translational drag, vertical", 0.0)
    drag_pq: float = param(HUMMINGBIRD.drag_p, "N.m.s/rad", "rotational damping, roll/pitch", 0.0)
    drag_r: float = param(HUMMINGBIRD.drag_r, "N.m.s/rad", "rotational damping, yaw", 0.0)

_IN = (vector("thrust_cmd", 4, "N", "commanded thrust of rotor {i}", start=0.0)
       + vector("alpha", 4, "1", "loss of effectiveness of rotor {i} (0 healthy, 1 lost)",
                lo=0.0, hi=1.0)
       + vector("wind_force", 3, "N", "wind force, NED component {i}")
       + vector("wind_moment", 3, "N.m", "wind moment, body component {i}"))
_OUT = (vector("eta", 3, "rad", "Euler angle {i} (phi, theta, psi)")
        + vector("pos", 3, "m", "position, NED component {i}")
        + vector("eta_dot", 3, "rad/s", "Euler rate {i}")
        + vector("vel", 3, "m/s", "velocity, NED component {i}")
        + vector("thrust", 4, "N", "actual thrust of rotor {i}")
        + vector("rotor_speed", 4, "rad/s", "speed of rotor {i}")
        + vector("omega", 3, "rad/s", "body angular velocity {i} (p, q, r)"))


class Plant(Component):
    """The quadrotor of eqs. (1)-(7) with limited, lagged, possibly damaged rotors.

    Inputs are ``thrust_cmd[1..4]`` (clipped to [0, f_max]), ``alpha[1..4]`` (clipped to [0, 1];
    the rotor delivers (1 - alpha) of its thrust and of its reaction torque), wind force (NED)
    and wind moment (body). Outputs: the measured state (C = I, eq. 32), actual rotor thrusts,
    rotor speeds and body rates.
    """

    NAME = "plant"
    INPUTS = _IN
    OUTPUTS = _OUT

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
        p = self.params
        self._m = p.mass
        self._inv_m = 1.0 / p.mass
        self._J = p.inertia
        self._lag = p.tau_up > 0.0 or p.tau_down > 0.0
        self._ip_kf = p.I_rotor / math.sqrt(p.k_f)
        self.x = [0.0] * 12
        self.f = [0.0] * 4
        self.reset()

    def reset(self) -> None:
        p = self.params
        self.x = [*p.eta0, *p.pos0, *p.eta_dot0, *p.vel0]
        self.f = [p.hover_thrust] * 4  # the motors start spinning at hover thrust
        self.update_outputs()

    def _deriv(self, s, fe, h_rotor, wf, wm):
        """d/dt of the 12 states of eq. (31) for delivered thrusts ``fe`` (N) and the rotors'
        net spin momentum ``h_rotor`` (kg m^2/s).

        Written out in floats with every sine and cosine taken once (the same terms as
        ``rigidbody.body_rates``, ``gyro``, ``hdot_omega``, ``h_times`` and ``body_z_axis``; a
        test checks the two forms agree).
        """
        p = self.params
        phi, theta, psi = s[0], s[1], s[2]
        phid, thetad, psid = s[6], s[7], s[8]
        vx, vy, vz = s[9], s[10], s[11]
        jx, jy, jz = self._J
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
        wdx = ((f2 + f3 - f1 - f4) * p.l_w - qr * rr * (jz - jy) - qr * h_rotor
               - p.drag_p * pr + wm[0]) / jx
        wdy = ((f1 + f2 - f3 - f4) * p.l_l - pr * rr * (jx - jz) + pr * h_rotor
               - p.drag_q * qr + wm[1]) / jy
        wdz = ((f2 - f1 + f4 - f3) * p.mu - pr * qr * (jy - jx) - p.drag_r * rr + wm[2]) / jz
        # eq. (6): eta_ddot = H_dot omega + H omega_dot
        sb = sp * wdy + cp * wdz
        thrust = (f1 + f2 + f3 + f4) * self._inv_m  # u = -thrust, eq. (1)
        inv_m = self._inv_m
        return [phid, thetad, psid, vx, vy, vz,
                phid * thetad * tt + thetad * psid / ct + wdx + sb * tt,
                -phid * psid * ct + cp * wdy - sp * wdz,
                phid * thetad / ct + thetad * psid * tt + sb / ct,
                -thrust * (cs * st * cp + ss * sp) + (wf[0] - p.drag_x * vx) * inv_m,
                -thrust * (ss * st * cp - cs * sp) + (wf[1] - p.drag_y * vy) * inv_m,
                -thrust * (ct * cp) + (wf[2] - p.drag_z * vz) * inv_m + p.g]

    def _deriv_reference(self, s, fe, h_rotor, wf, wm):
        """The same derivative through the shared helpers of ``rigidbody`` (tests only)."""
        p = self.params
        phi, theta, psi = s[0], s[1], s[2]
        phid, thetad, psid = s[6], s[7], s[8]
        jx, jy, jz = self._J
        tx, ty, tz = ((fe[1] + fe[2] - fe[0] - fe[3]) * p.l_w, (fe[0] + fe[1] - fe[2] - fe[3]) * p.l_l,
                      (fe[1] - fe[0] + fe[3] - fe[2]) * p.mu)
        pr, qr, rr = body_rates(phi, theta, phid, thetad, psid)
        px, py, pz = gyro(pr, qr, rr, jx, jy, jz, h_rotor)
        w = ((tx - px - p.drag_p * pr + wm[0]) / jx, (ty - py - p.drag_q * qr + wm[1]) / jy,
             (tz - pz - p.drag_r * rr + wm[2]) / jz)
        a = hdot_omega(phi, theta, phid, thetad, psid)
        b = h_times(phi, theta, *w)
        z = body_z_axis(phi, theta, psi)
        m, thrust = self._m, sum(fe)
        return [phid, thetad, psid, s[9], s[10], s[11], a[0] + b[0], a[1] + b[1], a[2] + b[2],
                (-thrust * z[0] - p.drag_x * s[9] + wf[0]) / m,
                (-thrust * z[1] - p.drag_y * s[10] + wf[1]) / m,
                (-thrust * z[2] - p.drag_z * s[11] + wf[2]) / m + p.g]

    def _stage(self, f0, fcmd, kexp, eff):
        """Motor thrusts at a stage time (exact first-order lag), delivered thrusts, momentum."""
        fe = [0.0, 0.0, 0.0, 0.0]
        h = 0.0
        ip_kf = self._ip_kf
        for i in range(4):
            fi = fcmd[i] + (f0[i] - fcmd[i]) * kexp[i]
            fe[i] = eff[i] * fi
            h -= YAW_SIGN[i] * eff[i] * ip_kf * math.sqrt(fi)
        return fe, h

    def step(self, t: float, dt: float) -> None:
        """RK4 on eq. (31); the motors' first-order lag is solved exactly at each stage time
        (the command is held over the step, so the thrust approaches it monotonically)."""
        p = self.params
        u = self.u
        fmax = p.f_max
        fcmd = [min(max(c, 0.0), fmax) for c in u[0:4]]
        eff = [1.0 - min(max(a, 0.0), 1.0) for a in u[4:8]]
        wf = u[8:11]
        wm = u[11:14]
        s = self.x
        f = self.f if self._lag else fcmd
        h = dt / p.n_substeps
        deriv = self._deriv
        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(p.n_substeps):
            taus = [(p.tau_up if c > fi else p.tau_down) if self._lag else 0.0
                    for c, fi in zip(fcmd, f)]
            k_half = [math.exp(-hh / tau) if tau > 0.0 else 0.0 for tau in taus]
            k_full = [k * k for k in k_half]
            fe0, h0 = self._stage(f, fcmd, (1.0, 1.0, 1.0, 1.0), eff)
            fe1, h1 = self._stage(f, fcmd, k_half, eff)
            fe2, h2 = self._stage(f, fcmd, k_full, eff)
            k1 = deriv(s, fe0, h0, wf, wm)
            k2 = deriv([a + hh * b for a, b in zip(s, k1)], fe1, h1, wf, wm)
            k3 = deriv([a + hh * b for a, b in zip(s, k2)], fe1, h1, wf, wm)
            k4 = deriv([a + h * b for a, b in zip(s, k3)], fe2, h2, wf, wm)
            s = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                 for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
            f = [c + (fi - c) * k for c, fi, k in zip(fcmd, f, k_full)]
        self.x = s
        self.f = [min(max(fi, 0.0), fmax) for fi in f]
        self.update_outputs()

    def update_outputs(self) -> None:
        p = self.params
        x = self.x
        alpha = [min(max(a, 0.0), 1.0) for a in self.u[4:8]]
        thrust = [(1.0 - a) * f for a, f in zip(alpha, self.f)]
        speed = [math.sqrt(max(f, 0.0) / p.k_f) for f in self.f]
        omega = body_rates(x[0], x[1], x[6], x[7], x[8])
        self.y = [*x, *thrust, *speed, *omega]

    def get_state(self) -> dict:
        return {"x": list(self.x), "f": list(self.f), "u": list(self.u)}

    def set_state(self, state: dict) -> None:
        self.x = [float(v) for v in state["x"]]
        self.f = [float(v) for v in state["f"]]
        self.u = [float(v) for v in state["u"]]
        self.update_outputs()
