"""Sliding-mode position and attitude controller with the yaw-based coordinate transformation
(paper eqs. 11-22) and a fault mode for an isolated rotor.

Normal mode: the outer loop (eqs. 11-16) gives a desired force; its direction gives the desired
roll and pitch in the frame turned by the measured yaw (eqs. 17-19, written exactly rather than
with the small-angle arctangents); the inner loop (eqs. 20-22) inverts the rotational dynamics of
eq. (7) and adds the sigmoid switching term; four rotors are allocated through the mixer of
eq. (4) with yaw given up first when a rotor saturates.

Fault mode (``rotor`` isolated by the detector while ``fault`` = 1): the isolated rotor is
commanded to zero, yaw is released and the three remaining rotors are allocated for thrust, roll
and pitch. ``fault_law`` chooses the attitude law there:

* 0, the paper's: eq. (22) without its yaw row, on Euler angles whose targets turn with the
  measured yaw (eq. 19) and whose rates carry that turning as feed-forward;
* 1 (default), reduced-attitude control of the thrust direction (the paper's ref. [37]; Mueller &
  D'Andrea, ICRA 2014): the sliding variable is the body-rate error against the rates that turn
  the body z axis onto the desired thrust direction, so the fast yaw spin enters exactly through
  the kinematics instead of through Euler-angle feed-forward. See docs/design.md for why.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .airframe import HUMMINGBIRD, ModelParams, state_vars
from .allocation import allocate2, allocate3, allocate4, inverse_mixers, pair_axes
from .controller_gains import DEGRADED as DEGRADED_GAINS, GAINS as FAULT_GAINS
from .errors import ParameterError
from .interface import Component, Var, layout, vector
from .params import param
from .rigidbody import YAW_SIGN, body_rates, body_z_axis, gyro, hdot_omega

__all__ = ["ControllerParams", "Controller", "DEFAULT_CONTROLLER", "IN", "OUT"]


@dataclass(frozen=True)
class ControllerParams(ModelParams):
    """Model values the controller inverts (defaults: the plant's airframe) and its gains."""

    # outer loop, eqs. (11)-(16)
    lambda_xy: float = param(1.5, "1/s", "sliding-surface slope lambda_x = lambda_y", 0.0, lo_open=True)
    lambda_z: float = param(2.0, "1/s", "sliding-surface slope lambda_z", 0.0, lo_open=True)
    rho_xy: float = param(4.0, "m/s2", "switching gain rho_x = rho_y", 0.0)
    rho_z: float = param(6.0, "m/s2", "switching gain rho_z", 0.0)
    eps_xy: float = param(1.0, "m/s", "sigmoid width epsilon_x = epsilon_y", 0.0, lo_open=True)
    eps_z: float = param(1.0, "m/s", "sigmoid width epsilon_z", 0.0, lo_open=True)
    ki_xy: float = param(1.5, "1/s2", "integral slope of the x, y sliding surfaces", 0.0)
    ki_z: float = param(3.0, "1/s2", "integral slope of the z sliding surface", 0.0)
    int_max_pos: float = param(2.0, "m/s2", "bound on the integral term of the outer loop", 0.0)
    tilt_max: float = param(0.6, "rad", "largest commanded tilt", 0.0, 1.4, lo_open=True)
    acc_ref_tau: float = param(0.5, "s", "time constant of the low-pass on the reference "
                               "acceleration (0: none)", 0.0, 10.0)
    tilt_rate_max: float = param(0.0, "rad/s", "largest rate of the desired roll and pitch in "
                                 "normal mode (0: no limit)", 0.0)
    # inner loop, eqs. (20)-(22)
    lambda_att: float = param(10.0, "1/s", "sliding-surface slope for roll and pitch", 0.0,
                              lo_open=True)
    lambda_yaw: float = param(3.0, "1/s", "sliding-surface slope for yaw", 0.0, lo_open=True)
    ki_att: float = param(25.0, "1/s2", "integral slope of the roll, pitch sliding surfaces", 0.0)
    ki_yaw: float = param(2.0, "1/s2", "integral slope of the yaw sliding surface", 0.0)
    int_max_att: float = param(40.0, "rad/s2", "bound on the integral term of the inner loop", 0.0)
    rho_att: float = param(80.0, "rad/s2", "switching gain for roll and pitch", 0.0)
    rho_yaw: float = param(10.0, "rad/s2", "switching gain for yaw", 0.0)
    eps_att: float = param(1.0, "rad/s", "sigmoid width for roll and pitch", 0.0, lo_open=True)
    eps_yaw: float = param(1.0, "rad/s", "sigmoid width for yaw", 0.0, lo_open=True)
    # fault mode
    fault_law: int = param(2, "", "attitude law in fault mode: 0 paper (Euler), 1 reduced "
                           "attitude, 2 two-rotor LQR on the thrust axis", 0, 2, type="Integer")
    lambda_red: float = param(10.0, "1/s", "reduced attitude: tilt-error decay rate", 0.0,
                              lo_open=True)
    rho_red: float = param(80.0, "rad/s2", "reduced attitude: switching gain", 0.0)
    eps_red: float = param(1.0, "rad/s", "reduced attitude: sigmoid width", 0.0, lo_open=True)
    latency_comp: int = param(0, "", "fault mode: sensor latency the two-rotor law predicts its "
                              "state over (a 40 rad/s spin turns the body 0.4 rad in 10 ms), "
                              "communication steps", 0, 1000, type="Integer")
    recover: float = param(0.5, "1", "fault mode: an isolated rotor stays isolated while its "
                           "estimate is at or above this, even when the detector's decision "
                           "clears (as Table 1 clears a partial loss)", 0.0, 1.0)
    give_up_tau: float = param(0.1, "s", "time constant of the low-pass on the isolated "
                               "rotor's estimate that decides giving it up for good", 0.0, 10.0)
    give_up: float = param(0.9, "1", "fault mode: an isolated rotor whose estimated loss of "
                           "effectiveness alpha_hat is below this keeps flying on what is left; "
                           "at or above it, it is not flown (two-rotor flight), for good once the "
                           "estimate low-passed over give_up_tau is there", 0.0, 1.0)
    tau_up: float = param(HUMMINGBIRD.tau_up, "s", "motor time constant, thrust rising, of the "
                          "controller's rotor model (0: none)", 0.0)
    tau_down: float = param(HUMMINGBIRD.tau_down, "s", "motor time constant, thrust falling, of "
                            "the controller's rotor model (0: none)", 0.0)
    tilt_max_fault: float = param(0.5, "rad", "largest commanded tilt in fault mode", 0.0, 1.4,
                                  lo_open=True)
    # measurement filter of the outer loop (0: the measurement as it is)
    vel_filter_tau: float = param(0.02, "s", "time constant of the low-pass on the measured "
                                  "velocity (0: none)", 0.0, 10.0)
    pos_filter_tau: float = param(0.0, "s", "time constant of the complementary filter on the "
                                  "measured position, the filtered velocity between (0: none)",
                                  0.0, 100.0)
    rate_filter_tau: float = param(0.0, "s", "time constant of the low-pass on the angular rates "
                                   "of the inner loop (Euler rates and body rates)", 0.0, 1.0)


DEFAULT_CONTROLLER = ControllerParams()
#: the controller for each sensor profile (``ssp/controller_<name>.ssv``): without noise the
#: measurement as it is; with motion capture a 20 ms low-pass on the velocity (it halves the
#: command jitter of a hover); outdoors (0.3 m of position noise) the outer loop flies on a
#: filtered position and velocity
PROFILES = {
    "ideal": dataclasses.replace(DEFAULT_CONTROLLER, vel_filter_tau=0.0),
    "mocap": DEFAULT_CONTROLLER,
    "outdoor": dataclasses.replace(DEFAULT_CONTROLLER, vel_filter_tau=0.05, pos_filter_tau=1.0),
}

_IN = (state_vars("measured")
       + vector("pos_ref", 3, "m", "reference position, NED component {i}")
       + vector("vel_ref", 3, "m/s", "reference velocity, NED component {i}")
       + vector("acc_ref", 3, "m/s2", "reference acceleration, NED component {i}")
       + (Var("yaw_ref", "rad", "reference yaw angle"),
          Var("fault", "", "fault decision of the detector (1 = fault)", "Integer", 0, 0, 1),
          Var("rotor", "", "rotor isolated by the detector (0 none, 1..4)", "Integer", 0, 0, 4))
       + vector("alpha_hat", 4, "1", "the detector's estimated loss of effectiveness of rotor "
                "{i} (left at 1 when not connected: an isolated rotor is then given up)",
                start=1.0, lo=0.0, hi=1.0))
_OUT = (vector("thrust_cmd", 4, "N", "thrust command of rotor {i}")
        + (Var("mode", "", "0 normal; 1..4 fault mode with that rotor given up; 5..8 fault mode "
               "with rotor mode - 4 flown on its estimated effectiveness", "Integer", 0),)
        + vector("eta_des", 3, "rad", "desired Euler angle {i} (psi: the measured one in fault mode)"))
#: index constants of the inputs and outputs
IN, OUT = layout(_IN), layout(_OUT)


def _sig(s: float, eps: float) -> float:
    """The sigmoid of eq. (16): s / (|s| + eps)."""
    return s / (abs(s) + eps)


def _clip(v: float, lim: float) -> float:
    return -lim if v < -lim else (lim if v > lim else v)


def _axis_in_body(phi, theta, psi, bx, by, bz):
    """The NED vector (bx, by, bz) in body coordinates: E_R_B^T b (eq. 1)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    return (cs * ct * bx + ss * ct * by - st * bz,
            (cs * st * sp - ss * cp) * bx + (ss * st * sp + cs * cp) * by + ct * sp * bz,
            (cs * st * cp + ss * sp) * bx + (ss * st * cp - cs * sp) * by + ct * cp * bz)


def _predict(na, nb, wa, wb, t_a, t_b, r, h, jx, jy, jz, tau):
    """(n_a, n_b, omega_a, omega_b) ``tau`` seconds ahead by the model the fault-mode gains are
    designed on, with r, the coupling c = (J_z - J_t) r + h and the torques held: in complex form
    w = omega_a + i omega_b, w_dot = i (c / J_t) w + T / J_t, and m = n_a + i n_b,
    m_dot = -i r m + i w (the rate taken as the mean of its two ends)."""
    jt = 0.5 * (jx + jy)
    th = ((jz - jt) * r + h) / jt * tau
    rot = complex(math.cos(th), math.sin(th))
    w0 = complex(wa, wb)
    tq = complex(t_a, t_b) * (tau / jt)
    w1 = rot * w0 + (tq if abs(th) < 1e-9 else (rot - 1.0) / complex(0.0, th) * tq)
    ph = -r * tau
    spin = complex(math.cos(ph), math.sin(ph))
    kern = tau if abs(ph) < 1e-9 else (1.0 - spin) / complex(0.0, r)
    m1 = spin * complex(na, nb) + 1j * 0.5 * (w0 + w1) * kern
    return m1.real, m1.imag, w1.real, w1.imag


def _interp_row(table, r: float):
    """The row of ``table`` (rows sorted by their first entry) linearly interpolated at r,
    held at the ends."""
    if r <= table[0][0]:
        return table[0]
    if r >= table[-1][0]:
        return table[-1]
    lo, hi = 0, len(table) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if table[mid][0] <= r:
            lo = mid
        else:
            hi = mid
    a, b = table[lo], table[hi]
    w = (r - a[0]) / (b[0] - a[0])
    return tuple(x + w * (y - x) for x, y in zip(a, b))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Controller(Component):
    """See the module docstring. Inputs at t give ``thrust_cmd`` held over [t, t + dt]."""

    NAME = "controller"
    INPUTS = _IN
    OUTPUTS = _OUT
    PROFILES = PROFILES
    # update_outputs() in initialization: the whole law on the present inputs; the desired roll
    # and pitch come from the outer loop's force (eqs. 11-19), its tilt limit from the mode
    INITIAL_DEPENDENCIES = {
        "thrust_cmd": ("*",),
        "mode": ("fault", "rotor", "alpha_hat", "fault_law", "give_up", "recover"),
        "eta_des": ("pos", "vel", "pos_ref", "vel_ref", "acc_ref", "eta[3]", "fault", "rotor",
                    "mass", "g", "drag_x", "drag_y", "drag_z", "lambda_xy", "lambda_z",
                    "rho_xy", "rho_z", "eps_xy", "eps_z", "ki_xy", "ki_z", "int_max_pos",
                    "tilt_max", "tilt_max_fault", "alpha_hat", "fault_law", "recover"),
        "eta_des[3]": ("yaw_ref", "eta[3]", "fault", "rotor", "alpha_hat", "fault_law",
                       "recover"),
    }

    #: inputs that move the outputs only in a given fault mode (alpha_hat[k] with rotor k
    #: isolated, and then only the rotors that push about its diagonal)
    CONDITIONAL_INPUTS = ("alpha_hat",)

    @classmethod
    def default_params(cls) -> ControllerParams:
        return DEFAULT_CONTROLLER

    def validate(self, p: ControllerParams) -> None:
        if p.f_max * 4.0 <= p.mass * p.g:
            raise ParameterError("f_max", p.f_max, "more than m g / 4", self.NAME)

    def __init__(self, params: ControllerParams | None = None):
        super().__init__(params)
        p = self.params
        # (T, tau) -> four rotors, and per lost rotor (T, tau_phi, tau_theta) -> the other three
        self._minv, self._minv3 = inverse_mixers(p.l_w, p.l_l, p.mu)
        # per lost rotor: the other diagonal's two rotors, their torque axis b and arm
        self._pairs = pair_axes(p.l_w, p.l_l)
        self.mode = 0
        self.reset()

    def reset(self) -> None:
        self.mode = 0
        self.given_up = 0  # the rotor given up in this fault mode (0: none yet)
        self.held = 0  # the rotor isolated last, kept while its estimate is at or above recover
        self.alpha_f = 0.0  # the isolated rotor's estimate, low-passed over give_up_tau
        self.integ = [0.0] * 6  # integrals of the x, y, z, phi, theta, psi errors, m.s / rad.s
        self._err = [0.0] * 6
        self.est = None  # filtered position and velocity (NED, m and m/s) once stepping
        self.acc = None  # the filtered reference acceleration, m/s2, once stepping
        self.rates = None  # filtered Euler rates and body rates (rad/s) once stepping
        self.att_ref = None  # the rate-limited desired roll and pitch (rad) once stepping
        self._att_next = None
        self._dt = 0.0
        p = self.params
        self.y = [p.mass * p.g / 4.0] * 4 + [0, 0.0, 0.0, 0.0]  # hover until the first step
        self.motors = [p.mass * p.g / 4.0] * 4  # the rotors' thrusts as the motor model has them, N

    # --- outer loop -------------------------------------------------------------------------
    def _filter(self, dt: float) -> None:
        """The outer loop's position and velocity: a first-order low-pass of the measured
        velocity, and a complementary filter of the position (integrating that velocity, pulled
        towards the measured position with ``pos_filter_tau``); zero time constants pass the
        measurement through."""
        p = self.params
        u = self.u
        eta, etad = u[IN.eta:IN.eta + 3], u[IN.eta_dot:IN.eta_dot + 3]
        wm = list(body_rates(eta[0], eta[1], *etad))
        if self.rates is None or p.rate_filter_tau <= 0.0:
            self.rates = [list(etad), wm]
        else:
            a = 1.0 - math.exp(-dt / p.rate_filter_tau)
            ef, wf = self.rates
            self.rates = [[v + a * (m - v) for v, m in zip(ef, etad)],
                          [v + a * (m - v) for v, m in zip(wf, wm)]]
        ar = u[IN.acc_ref:IN.acc_ref + 3]
        if self.acc is None or p.acc_ref_tau <= 0.0:
            self.acc = list(ar)
        else:
            a = 1.0 - math.exp(-dt / p.acc_ref_tau)
            self.acc = [v + a * (m - v) for v, m in zip(self.acc, ar)]
        pm, vm = u[IN.pos:IN.pos + 3], u[IN.vel:IN.vel + 3]
        if self.est is None:
            self.est = [list(pm), list(vm)]
            return
        pf, vf = self.est
        if p.vel_filter_tau > 0.0:
            a = 1.0 - math.exp(-dt / p.vel_filter_tau)
            vf = [v + a * (m - v) for v, m in zip(vf, vm)]
        else:
            vf = list(vm)
        if p.pos_filter_tau > 0.0:
            a = 1.0 - math.exp(-dt / p.pos_filter_tau)
            pred = [x + dt * v for x, v in zip(pf, vf)]
            pf = [x + a * (m - x) for x, m in zip(pred, pm)]
        else:
            pf = list(pm)
        self.est = [pf, vf]

    def _desired_force(self, tilt_max: float):
        """Desired force (NED), N, from the position SMC (eqs. 11-16) plus known drag."""
        p = self.params
        u = self.u
        if self.est is None:
            pos, vel = u[IN.pos:IN.pos + 3], u[IN.vel:IN.vel + 3]
        else:
            pos, vel = self.est
        out = []
        integ = self.integ
        err = self._err
        for i in range(3):
            e = pos[i] - u[IN.pos_ref + i]
            ed = vel[i] - u[IN.vel_ref + i]
            lam, ki, rho, eps = ((p.lambda_z, p.ki_z, p.rho_z, p.eps_z) if i == 2
                                 else (p.lambda_xy, p.ki_xy, p.rho_xy, p.eps_xy))
            ie = _clip(ki * integ[i], p.int_max_pos)
            s = ed + lam * e + ie  # eqs. (11)-(13) with an integral term
            acc = u[IN.acc_ref + i] if self.acc is None else self.acc[i]
            a = acc - lam * ed - ki * e - rho * _sig(s, eps)  # eqs. (14)-(16)
            err[i] = e
            out.append(a)
        fx = p.mass * out[0] + p.drag_x * vel[0]
        fy = p.mass * out[1] + p.drag_y * vel[1]
        fz = p.mass * (out[2] - p.g) + p.drag_z * vel[2]
        # limit the tilt of the desired force, keeping its vertical part
        if fz > -1e-6:
            fz = -1e-6
        horiz = math.hypot(fx, fy)
        lim = -fz * math.tan(tilt_max)
        if horiz > lim:
            k = lim / horiz
            fx, fy = fx * k, fy * k
        return fx, fy, fz

    # --- step ------------------------------------------------------------------------------
    def step(self, t: float, dt: float) -> None:
        """Command from the inputs at t, then integrate the tracking errors over the step."""
        mode_before = self.mode
        self._filter(dt)
        self._dt = dt
        self.update_outputs()
        self.att_ref = self._att_next
        p = self.params
        if self.mode != mode_before:
            self.integ[3:6] = [0.0, 0.0, 0.0]  # the attitude integrators belong to one mode
        # the isolated rotor is given up for good once its low-passed estimate says it is gone
        lost = self.mode - 4 if self.mode > 4 else self.mode
        self.held = lost
        if lost == 0:
            self.given_up, self.alpha_f = 0, 0.0
        elif self.given_up != lost:
            alpha = min(max(self.u[IN.alpha_hat + lost - 1], 0.0), 1.0)
            a = 1.0 if p.give_up_tau <= 0.0 else 1.0 - math.exp(-dt / p.give_up_tau)
            self.alpha_f += a * (alpha - self.alpha_f)
            if self.alpha_f >= p.give_up:
                self.given_up = lost
        lims = (p.int_max_pos / max(p.ki_xy, 1e-12), p.int_max_pos / max(p.ki_xy, 1e-12),
                p.int_max_pos / max(p.ki_z, 1e-12), p.int_max_att / max(p.ki_att, 1e-12),
                p.int_max_att / max(p.ki_att, 1e-12), p.int_max_att / max(p.ki_yaw, 1e-12))
        self.integ = [_clip(v + e * dt, lim) for v, e, lim in zip(self.integ, self._err, lims)]
        # the motor model: each rotor's thrust follows its command (held over the step) with the
        # first-order lag of the plant's motors, solved exactly over dt
        y = self.y
        for i in range(4):
            cmd, f = y[OUT.thrust_cmd + i], self.motors[i]
            tau = p.tau_up if cmd > f else p.tau_down
            self.motors[i] = cmd if tau <= 0.0 else cmd + (f - cmd) * math.exp(-dt / tau)

    def update_outputs(self) -> None:
        p = self.params
        u = self.u
        phi, theta, psi = u[IN.eta], u[IN.eta + 1], u[IN.eta + 2]
        if self.rates is None:
            phid, thetad, psid = u[IN.eta_dot], u[IN.eta_dot + 1], u[IN.eta_dot + 2]
        else:
            phid, thetad, psid = self.rates[0]
        fault = int(round(u[IN.fault]))
        rotor = int(round(u[IN.rotor]))
        lost = rotor if (fault == 1 and 1 <= rotor <= 4) else 0
        if (lost == 0 and self.held and p.fault_law == 2
                and u[IN.alpha_hat + self.held - 1] >= p.recover):
            lost = self.held  # a partial loss the decision has cleared is still there
        alpha = 0.0
        if lost and self.given_up != lost:
            alpha = min(max(u[IN.alpha_hat + lost - 1], 0.0), 1.0)
            degraded = alpha < p.give_up and p.fault_law == 2
        else:
            degraded = False
        mode = lost + 4 if degraded else lost
        self.mode = mode
        tilt_max = p.tilt_max if mode == 0 else p.tilt_max_fault
        mode_in = mode
        mode = lost
        fx, fy, fz = self._desired_force(tilt_max)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        # desired body z axis (down) in NED, and its components in the yaw-turned frame (eq. 19)
        bx, by, bz = -fx / fn, -fy / fn, -fz / fn
        cs, ss = math.cos(psi), math.sin(psi)
        bxh = cs * bx + ss * by
        byh = -ss * bx + cs * by
        phi_d = math.asin(max(-1.0, min(1.0, -byh)))  # exact form of eqs. (17)-(19)
        theta_d = math.atan2(bxh, bz)
        zx, zy, zz = body_z_axis(phi, theta, psi)
        # thrust: the desired force projected on the body axis (eq. 15 uses its vertical part)
        thrust = max(0.0, -(fx * zx + fy * zy + fz * zz))
        if self.rates is None:
            pr, qr, rr = body_rates(phi, theta, phid, thetad, psid)
        else:
            pr, qr, rr = self.rates[1]
        jx, jy, jz = p.J_x, p.J_y, p.J_z
        h_rot = self._rotor_momentum()
        gx, gy, gz = gyro(pr, qr, rr, jx, jy, jz, h_rot)
        # the desired roll and pitch move at most tilt_rate_max (normal mode; in fault mode the
        # limited values follow the desired ones, so a return to normal mode starts from them)
        ff1 = ff2 = 0.0
        prev = self.att_ref
        if mode == 0 and prev is not None and p.tilt_rate_max > 0.0 and self._dt > 0.0:
            lim = p.tilt_rate_max * self._dt
            r1 = prev[0] + _clip(phi_d - prev[0], lim)
            r2 = prev[1] + _clip(theta_d - prev[1], lim)
            ff1, ff2 = (r1 - prev[0]) / self._dt, (r2 - prev[1]) / self._dt
            phi_d, theta_d = r1, r2
        self._att_next = (phi_d, theta_d)
        if mode == 0:
            # eqs. (20)-(22): Euler-angle SMC with the inverse of eq. (7)
            e1, e2 = phi - phi_d, theta - theta_d
            e3 = _wrap(psi - u[IN.yaw_ref])
            # the targets turn with the measured yaw (eq. 19): their rates as feed-forward
            d1, d2 = psid * theta_d + ff1, -psid * phi_d + ff2
            ed1, ed2, ed3 = phid - d1, thetad - d2, psid
            integ, lim = self.integ, p.int_max_att
            s1 = ed1 + p.lambda_att * e1 + _clip(p.ki_att * integ[3], lim)
            s2 = ed2 + p.lambda_att * e2 + _clip(p.ki_att * integ[4], lim)
            s3 = ed3 + p.lambda_yaw * e3 + _clip(p.ki_yaw * integ[5], lim)
            a1 = (-psid * psid * phi_d - p.lambda_att * ed1 - p.ki_att * e1
                  - p.rho_att * _sig(s1, p.eps_att))
            a2 = (-psid * psid * theta_d - p.lambda_att * ed2 - p.ki_att * e2
                  - p.rho_att * _sig(s2, p.eps_att))
            a3 = -p.lambda_yaw * ed3 - p.ki_yaw * e3 - p.rho_yaw * _sig(s3, p.eps_yaw)
            self._err[3:6] = [e1, e2, e3]
            h1, h2, h3 = hdot_omega(phi, theta, phid, thetad, psid)
            wdx, wdy, wdz = body_rates(phi, theta, a1 - h1, a2 - h2, a3 - h3)  # H^-1 (...)
            tx = jx * wdx + gx + p.drag_p * pr
            ty = jy * wdy + gy + p.drag_q * qr
            tz = jz * wdz + gz + p.drag_r * rr
            f = allocate4(self._minv, p.f_max, thrust, tx, ty, tz)
        else:
            self._err[3:6] = [0.0, 0.0, 0.0]
            if p.fault_law == 2:
                # two-rotor flight: the collective keeps the vertical force first (the tilt
                # only costs thrust) up to 60 deg of tilt; beyond, it fades with zz^2, for
                # there the thrust would mostly push sideways; the pair's differential holds
                # the thrust axis
                thrust = max(thrust, -fz / zz if zz >= 0.5 else -fz * max(zz, 0.0) * 4.0)
                p1, p2, o, b1, b2, arm, arm_o = self._pairs[mode - 1]
                fm = self.motors
                eff = 1.0 - alpha if mode_in > 4 else 0.0  # what is left of the isolated rotor
                t_a = arm_o * (fm[o] - eff * fm[mode - 1])  # it sits opposite o: arm -arm_o
                tau_b, tau_a = self._fault_lqr(mode, phi, theta, psi, bx, by, bz, pr, qr, rr,
                                               b1, b2, arm * (fm[p1] - fm[p2]), t_a,
                                               mode_in > 4, h_rot)
                f = [0.0, 0.0, 0.0, 0.0]
                if mode_in > 4:
                    # the torque about a from the isolated rotor (on what is left of it) or
                    # from the one opposite; their thrust counts in the collective
                    need = tau_a / arm_o
                    fo = min(need, p.f_max) if need > 0.0 else 0.0
                    fl = min(-need, eff * p.f_max) if need < 0.0 else 0.0
                    f[o], f[mode - 1] = fo, fl / eff
                    thrust = max(thrust - fo - fl, 0.0)
                f[p1], f[p2] = allocate2(p.f_max, thrust, tau_b / arm)
                y = self.y
                y[OUT.thrust_cmd:OUT.thrust_cmd + 4] = f
                y[OUT.mode] = mode_in
                y[OUT.eta_des:OUT.eta_des + 3] = [phi_d, theta_d, psi]
                return
            if p.fault_law == 0:
                tx, ty = self._fault_euler(phi, theta, phid, thetad, psid, phi_d, theta_d,
                                           pr, qr, gx, gy)
            else:
                tx, ty = self._fault_reduced(phi, theta, psi, bx, by, bz, pr, qr, rr, gx, gy)
            keep, mi = self._minv3[mode - 1]
            f = allocate3(keep, mi, p.f_max, thrust, tx, ty)
        y = self.y
        y[OUT.thrust_cmd:OUT.thrust_cmd + 4] = f
        y[OUT.mode] = mode
        y[OUT.eta_des:OUT.eta_des + 3] = [phi_d, theta_d, u[IN.yaw_ref] if mode == 0 else psi]

    def _rotor_momentum(self) -> float:
        """Rotors' net spin momentum about body z from the last commands, kg m^2/s."""
        p = self.params
        h = 0.0
        for i in range(4):
            h -= YAW_SIGN[i] * p.I_rotor * math.sqrt(max(self.y[OUT.thrust_cmd + i], 0.0) / p.k_f)
        return h

    def _fault_euler(self, phi, theta, phid, thetad, psid, phi_d, theta_d, pr, qr, gx, gy):
        """The paper's fault mode: eq. (22) on roll and pitch only, targets turning with yaw."""
        p = self.params
        e1, e2 = phi - phi_d, theta - theta_d
        d1, d2 = psid * theta_d, -psid * phi_d
        ed1, ed2 = phid - d1, thetad - d2
        s1 = ed1 + p.lambda_att * e1
        s2 = ed2 + p.lambda_att * e2
        a1 = -psid * psid * phi_d - p.lambda_att * ed1 - p.rho_att * _sig(s1, p.eps_att)
        a2 = -psid * psid * theta_d - p.lambda_att * ed2 - p.rho_att * _sig(s2, p.eps_att)
        h1, h2, h3 = hdot_omega(phi, theta, phid, thetad, psid)
        # yaw released: its Euler acceleration is whatever it is; take the present one (h3)
        wdx, wdy, _ = body_rates(phi, theta, a1 - h1, a2 - h2, 0.0)
        return (p.J_x * wdx + gx + p.drag_p * pr, p.J_y * wdy + gy + p.drag_q * qr)

    def _fault_lqr(self, mode, phi, theta, psi, bx, by, bz, pr, qr, rr, b1, b2, t_b, t_a,
                   degraded=False, h_rot=0.0):
        """Two-rotor attitude law: the LQR of ``orchestrator/design.fault_model`` on (n_a, n_b,
        omega_a, omega_b, T_b, T_a), scheduled on the measured yaw rate; T_b and T_a are the
        torques of the pair and of the opposite rotor as the motor model has them; returns the
        pair's torque command u_b and (``degraded``: a rotor with effectiveness left, flown with
        the :data:`DEGRADED_GAINS`) the torque command about a, u_a, N m (else 0).

        n is the desired thrust axis in body coordinates, b the pair's torque axis and
        a = (b_y, -b_x), so that (a, b, z) is right-handed; the gyroscopic
        coupling of the spinning body turns a rate about a into one about b, which the pair
        can then stop (Mueller & D'Andrea, relaxed hover, IJRR 2016)."""
        nx, ny, _ = _axis_in_body(phi, theta, psi, bx, by, bz)
        na, nb = b2 * nx - b1 * ny, b1 * nx + b2 * ny
        wa, wb = b2 * pr - b1 * qr, b1 * pr + b2 * qr
        p = self.params
        if p.latency_comp > 0 and self._dt > 0.0:
            na, nb, wa, wb = _predict(na, nb, wa, wb, t_a, t_b, rr, h_rot, p.J_x, p.J_y, p.J_z,
                                      p.latency_comp * self._dt)
        table = (DEGRADED_GAINS if degraded else FAULT_GAINS)[YAW_SIGN[mode - 1]]
        k = _interp_row(table, rr)
        u_b = -(k[1] * na + k[2] * nb + k[3] * wa + k[4] * wb + k[5] * t_b + k[6] * t_a)
        if not degraded:
            return u_b, 0.0
        return u_b, -(k[7] * na + k[8] * nb + k[9] * wa + k[10] * wb + k[11] * t_b + k[12] * t_a)

    def _fault_reduced(self, phi, theta, psi, bx, by, bz, pr, qr, rr, gx, gy):
        """Reduced-attitude SMC of the thrust direction (ref. [37])."""
        p = self.params
        # desired axis in body coordinates: n = B_R_E b_d (R^T of eq. 1)
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        ss, cs = math.sin(psi), math.cos(psi)
        # rows of R^T: body x, y axes in NED
        ex = (cs * ct, ss * ct, -st)
        ey = (cs * st * sp - ss * cp, ss * st * sp + cs * cp, ct * sp)
        ez = (cs * st * cp + ss * sp, ss * st * cp - cs * sp, ct * cp)
        nx = ex[0] * bx + ex[1] * by + ex[2] * bz
        ny = ey[0] * bx + ey[1] * by + ey[2] * bz
        nz = max(ez[0] * bx + ez[1] * by + ez[2] * bz, 0.2)
        lam = p.lambda_red
        # kinematics of a fixed world vector seen from the body: n_dot = n x omega.
        # Rates that make (n_x, n_y) decay at lam, the spin r included:
        p_d = (nx * rr - lam * ny) / nz
        q_d = (ny * rr + lam * nx) / nz
        # feed-forward of their change from the kinematics at the present rates
        nxd = ny * rr - nz * qr
        nyd = nz * pr - nx * rr
        pd_dot = (nxd * rr - lam * nyd) / nz
        qd_dot = (nyd * rr + lam * nxd) / nz
        s1 = pr - p_d
        s2 = qr - q_d
        wdx = pd_dot - lam * s1 - p.rho_red * _sig(s1, p.eps_red)
        wdy = qd_dot - lam * s2 - p.rho_red * _sig(s2, p.eps_red)
        return (p.J_x * wdx + gx + p.drag_p * pr, p.J_y * wdy + gy + p.drag_q * qr)

    def get_state(self) -> dict:
        return {"mode": self.mode, "given_up": self.given_up, "held": self.held, "alpha_f": self.alpha_f, "integ": list(self.integ), "u": list(self.u),
                "y": list(self.y), "est": self.est, "rates": self.rates,
                "motors": list(self.motors), "att_ref": self.att_ref, "dt": self._dt,
                "acc": self.acc}

    def set_state(self, state: dict) -> None:
        self.mode = int(state["mode"])
        self.given_up = int(state["given_up"])
        self.held = int(state["held"])
        self.alpha_f = float(state["alpha_f"])
        self.integ = [float(v) for v in state["integ"]]
        self.u = [float(v) for v in state["u"]]
        self.y = [float(v) if i != OUT.mode else int(v) for i, v in enumerate(state["y"])]
        self.est = None if state["est"] is None else [[float(v) for v in x] for x in state["est"]]
        self.rates = None if state["rates"] is None else [[float(v) for v in x]
                                                          for x in state["rates"]]
        self.motors = [float(v) for v in state["motors"]]
        self.att_ref = None if state["att_ref"] is None else tuple(float(v)
                                                                   for v in state["att_ref"])
        self._att_next = self.att_ref
        self._dt = float(state["dt"])
        self.acc = None if state["acc"] is None else [float(v) for v in state["acc"]]
