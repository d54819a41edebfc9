"""Sliding-mode position and attitude controller with the yaw-based coordinate transformation
(paper eqs. 11-22) and a fault mode for an isolated rotor.

Normal mode: the outer loop (eqs. 11-16) gives a desired force; its direction gives the desired
roll and pitch in the frame turned by the measured yaw (eqs. 17-19, written exactly rather than
with the small-angle arctangents); the inner loop (eqs. 20-22) inverts the rotational dynamics of
eq. (7) and adds the sigmoid switching term; four rotors are allocated through the mixer of
eq. (4) with yaw given up first when a rotor saturates.

Fault mode (``rotor`` isolated by the detector while ``fault`` = 1; the laws are in
:mod:`.fault_laws`; the outer loop's horizontal gains are its own while the spin is slow),
``fault_law``:

* 2 (default), two-rotor flight: the isolated rotor (probed until given up) and the one
  opposite it are off, yaw is released, the other diagonal's pair holds the thrust axis with an
  LQR scheduled on the yaw rate, its collective weighing the vertical force above the
  horizontal; a rotor the detector's estimate ``alpha_hat`` still sees working (below
  ``give_up``) is flown on what is left of it instead;
* 1, reduced-attitude SMC of the thrust direction on the three remaining rotors (the paper's
  ref. [37]);
* 0, the paper's: eq. (22) without its yaw row, on Euler angles whose targets turn with the
  measured yaw (eq. 19), on the three remaining rotors.

While a fault is decided and no rotor isolated, the normal mode commands no yaw torque and, for
its first ``alarm_lowering`` seconds, gives its torques by lowering rotors only. A motor model
(the plant's first-order lags) keeps the thrust each rotor is giving; the reference acceleration
is low-passed (``acc_ref_tau``). docs/design.md has every deviation from the paper with its
measured reason.
"""
from __future__ import annotations

import math

from . import compiled
from .airframe import state_vars
from .allocation import (allocate2, allocate3, allocate4, allocate4_lowering, allocate_a,
                         inverse_mixers, pair_axes)
from .controller_params import DEFAULT_CONTROLLER, PROFILES, ControllerParams
from .errors import ParameterError
from .fault_laws import (euler_torques, fault_gain_weight, reduced_torques, sig as _sig,
                         two_rotor_collective, two_rotor_torques)
from .interface import Component, Var, layout, vector
from .memo import StepMemo
from .rigidbody import body_rates, body_z_axis, gyro, hdot_omega, rotor_momentum

__all__ = ["ControllerParams", "Controller", "DEFAULT_CONTROLLER", "IN", "OUT"]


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


def _clip(v: float, lim: float) -> float:
    return -lim if v < -lim else (lim if v > lim else v)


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
                    "lambda_xy_fault", "rho_xy_fault", "ki_xy_fault", "fault_gain_spin",
                    "fault_gain_fade", "eta_dot[3]",
                    "tilt_max", "tilt_max_fault", "alpha_hat", "fault_law", "recover"),
        "eta_des[3]": ("yaw_ref", "eta[3]", "fault", "rotor", "alpha_hat", "fault_law",
                       "recover"),
    }

    #: inputs that move the outputs only in a given fault mode (alpha_hat[k] with rotor k
    #: isolated, and then only the rotors that push about its diagonal; the yaw rate eta_dot[3]
    #: moves eta_des only in fault mode, while the fault-mode gains fade between 15 and 25 rad/s)
    CONDITIONAL_INPUTS = ("alpha_hat", "eta_dot")

    @classmethod
    def default_params(cls) -> ControllerParams:
        return DEFAULT_CONTROLLER

    def validate(self, p: ControllerParams) -> None:
        if p.f_max * 4.0 <= p.mass * p.g:
            raise ParameterError("f_max", p.f_max, "more than m g / 4", self.NAME)
        if p.probe_thrust > p.f_max:
            raise ParameterError("probe_thrust", p.probe_thrust, f"at most f_max ({p.f_max} N)",
                                 self.NAME)

    def __init__(self, params: ControllerParams | None = None):
        super().__init__(params)
        p = self.params
        # (T, tau) -> four rotors, and per lost rotor (T, tau_phi, tau_theta) -> the other three
        self._minv, self._minv3 = inverse_mixers(p.l_w, p.l_l, p.mu)
        # per lost rotor: the other diagonal's two rotors, their torque axis b and arm
        self._pairs = pair_axes(p.l_w, p.l_l)
        # the compiled twin's constants (None: its parameters are not its types; the Python)
        self._flat = compiled.controller_constants(p, self._minv, self._minv3, self._pairs, IN,
                                                  OUT)
        self.mode = 0
        self.reset()

    def reset(self) -> None:
        self.mode = 0
        self.given_up = 0  # the rotor given up in this fault mode (0: none yet)
        self.alarm_time = 0.0  # how long the decision has been up with no rotor isolated, s
        self.held = 0  # the rotor isolated last, kept while its estimate is at or above recover
        self.alpha_f = 0.0  # the isolated rotor's estimate, low-passed over give_up_tau (it
        # decides giving the rotor up and keeping it isolated after the decision clears)
        self.integ = [0.0] * 6  # integrals of the x, y, z, phi, theta, psi errors, m.s / rad.s
        self._err = [0.0] * 6
        self.est = None  # filtered position and velocity (NED, m and m/s) once stepping
        self.acc = None  # the filtered reference acceleration, m/s2, once stepping
        self.rates = None  # filtered Euler rates and body rates (rad/s) once stepping
        self.att_ref = None  # the rate-limited desired roll and pitch (rad) once stepping
        self._att_next = None
        self._dt = 0.0
        self._per_dt = StepMemo()  # per step size, its constants (_step_constants)
        p = self.params
        self.y = [p.mass * p.g / 4.0] * 4 + [0, 0.0, 0.0, 0.0]  # hover until the first step
        self.motors = [p.mass * p.g / 4.0] * 4  # the rotors' thrusts as the motor model has them, N

    def _step_constants(self, dt: float) -> tuple:
        """What a step of ``dt`` takes that does not change from step to step, computed once
        per step size (the same expressions as written out where they are used): the low-pass
        gains 1 - exp(-dt / tau) of the rate, reference-acceleration, velocity and position
        filters and of the give-up estimate (None where that filter is off), the motor model's
        exp(-dt / tau_up) and exp(-dt / tau_down) (None: no lag), and the integrators'
        limits. The master's clock hands a few step sizes that differ in their last bits
        (:mod:`.memo`): each size's constants are kept."""
        return self._per_dt.of(dt, self._constants_of)

    def _constants_of(self, dt: float) -> tuple:
        p = self.params

        def gain(tau: float):
            return 1.0 - math.exp(-dt / tau) if tau > 0.0 else None

        lims = (p.int_max_pos / max(p.ki_xy, 1e-12), p.int_max_pos / max(p.ki_xy, 1e-12),
                p.int_max_pos / max(p.ki_z, 1e-12), p.int_max_att / max(p.ki_att, 1e-12),
                p.int_max_att / max(p.ki_att, 1e-12), p.int_max_att / max(p.ki_yaw, 1e-12))
        constants = (gain(p.rate_filter_tau), gain(p.acc_ref_tau), gain(p.vel_filter_tau),
                     gain(p.pos_filter_tau), 1.0 if p.give_up_tau <= 0.0 else gain(p.give_up_tau),
                     math.exp(-dt / p.tau_up) if p.tau_up > 0.0 else None,
                     math.exp(-dt / p.tau_down) if p.tau_down > 0.0 else None, lims)
        return constants

    # --- outer loop -------------------------------------------------------------------------
    def _filter(self, dt: float) -> None:
        """The outer loop's position and velocity: a first-order low-pass of the measured
        velocity, and a complementary filter of the position (integrating that velocity, pulled
        towards the measured position with ``pos_filter_tau``); zero time constants pass the
        measurement through."""
        u = self.u
        a_rate, a_acc, a_vel, a_pos = self._step_constants(dt)[:4]
        eta, etad = u[IN.eta:IN.eta + 3], u[IN.eta_dot:IN.eta_dot + 3]
        wm = list(body_rates(eta[0], eta[1], *etad))
        if self.rates is None or a_rate is None:
            self.rates = [list(etad), wm]
        else:
            a = a_rate  # 1 - exp(-dt / rate_filter_tau)
            ef, wf = self.rates
            self.rates = [[v + a * (m - v) for v, m in zip(ef, etad)],
                          [v + a * (m - v) for v, m in zip(wf, wm)]]
        ar = u[IN.acc_ref:IN.acc_ref + 3]
        if self.acc is None or a_acc is None:
            self.acc = list(ar)
        else:
            a = a_acc  # 1 - exp(-dt / acc_ref_tau)
            self.acc = [v + a * (m - v) for v, m in zip(self.acc, ar)]
        pm, vm = u[IN.pos:IN.pos + 3], u[IN.vel:IN.vel + 3]
        if self.est is None:
            self.est = [list(pm), list(vm)]
            return
        pf, vf = self.est
        if a_vel is not None:
            a = a_vel  # 1 - exp(-dt / vel_filter_tau)
            vf = [v + a * (m - v) for v, m in zip(vf, vm)]
        else:
            vf = list(vm)
        if a_pos is not None:
            a = a_pos  # 1 - exp(-dt / pos_filter_tau)
            pred = [x + dt * v for x, v in zip(pf, vf)]
            pf = [x + a * (m - x) for x, m in zip(pred, pm)]
        else:
            pf = list(pm)
        self.est = [pf, vf]

    def _desired_force(self, tilt_max: float, fault: bool = False):
        """Desired force (NED), N, from the position SMC (eqs. 11-16) plus known drag; in fault
        mode (``fault``) with the horizontal gains of the fault mode."""
        p = self.params
        u = self.u
        if self.est is None:
            pos, vel = u[IN.pos:IN.pos + 3], u[IN.vel:IN.vel + 3]
        else:
            pos, vel = self.est
        out = []
        integ = self.integ
        err = self._err
        if fault:
            w = fault_gain_weight(p, self.u[IN.eta_dot + 2] if self.rates is None
                                  else self.rates[0][2])
            xy = (p.lambda_xy + w * (p.lambda_xy_fault - p.lambda_xy),
                  p.ki_xy + w * (p.ki_xy_fault - p.ki_xy),
                  p.rho_xy + w * (p.rho_xy_fault - p.rho_xy), p.eps_xy)
        else:
            xy = (p.lambda_xy, p.ki_xy, p.rho_xy, p.eps_xy)
        for i in range(3):
            e = pos[i] - u[IN.pos_ref + i]
            ed = vel[i] - u[IN.vel_ref + i]
            lam, ki, rho, eps = (p.lambda_z, p.ki_z, p.rho_z, p.eps_z) if i == 2 else xy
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
        if compiled.NATIVE and self._flat is not None:
            # the same step in C (components/_native_controller.c), on the same state; None
            # for a step it does not take (an input that is not an exact finite float or int,
            # a step where the Python would raise): the Python below takes it
            out = compiled.twins.controller_step(
                self.u, self.y, self.integ, self._err, self.motors, self.est, self.acc,
                self.rates, self.att_ref, self.mode, self.given_up, self.held, self.alpha_f,
                self.alarm_time, dt, self._step_constants(dt), self._flat)
            if out is not None:
                (self.mode, self.given_up, self.held, self.alpha_f, self.alarm_time, self.est,
                 self.acc, self.rates, self.att_ref) = out
                self._att_next, self._dt = self.att_ref, dt
                return
        mode_before = self.mode
        self._filter(dt)
        self._dt = dt
        self.update_outputs()
        alarm = self.mode == 0 and int(round(self.u[IN.fault])) == 1
        self.alarm_time = self.alarm_time + dt if alarm else 0.0
        self.att_ref = self._att_next
        p = self.params
        if self.mode != mode_before:
            self.integ[3:6] = [0.0, 0.0, 0.0]  # the attitude integrators belong to one mode
        # the isolated rotor is given up for good once its low-passed estimate says it is gone
        lost = self.mode - 4 if self.mode > 4 else self.mode
        self.held = lost
        a_give_up, e_up, e_down, lims = self._step_constants(dt)[4:]
        if lost == 0:
            self.given_up, self.alpha_f = 0, 0.0
        else:
            alpha = min(max(self.u[IN.alpha_hat + lost - 1], 0.0), 1.0)
            self.alpha_f += a_give_up * (alpha - self.alpha_f)
            if self.alpha_f >= p.give_up:
                self.given_up = lost
        self.integ = [_clip(v + e * dt, lim) for v, e, lim in zip(self.integ, self._err, lims)]
        # the motor model (airframe.motor_lag): each rotor's thrust follows its command, held
        # over the step, with exp(-dt / tau) of the step size
        cmds = self.y[OUT.thrust_cmd:OUT.thrust_cmd + 4]
        self.motors = [(cmd if e_up is None else cmd + (f - cmd) * e_up) if cmd > f else
                       (cmd if e_down is None else cmd + (f - cmd) * e_down)
                       for f, cmd in zip(self.motors, cmds)]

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
        if lost == 0 and self.held and p.fault_law == 2 and self.alpha_f >= p.recover:
            lost = self.held  # a partial loss the decision has cleared is still there
        alpha = 0.0
        if lost and self.given_up != lost:
            alpha = min(max(u[IN.alpha_hat + lost - 1], 0.0), 1.0)
            degraded = alpha < p.give_up and p.fault_law == 2
        else:
            degraded = False
        mode_in = lost + 4 if degraded else lost
        self.mode = mode_in
        tilt_max = p.tilt_max if lost == 0 else p.tilt_max_fault
        mode = lost
        fx, fy, fz = self._desired_force(tilt_max, mode_in != 0)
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
        h_rot = rotor_momentum(self.y[OUT.thrust_cmd:OUT.thrust_cmd + 4], p.I_rotor, p.k_f,
                               mode_in if mode_in <= 4 else 0)  # not the rotor not flown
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
            if fault == 1 and p.alarm_yaw_release:
                tz = 0.0  # a rotor is lost, not yet isolated: yaw released (deviation 7)
            if fault == 1 and self.alarm_time < p.alarm_lowering:  # deviation 8
                f = allocate4_lowering(self._minv, p.f_max, thrust, tx, ty, tz)
            else:
                f = allocate4(self._minv, p.f_max, thrust, tx, ty, tz)
        else:
            self._err[3:6] = [0.0, 0.0, 0.0]
            if p.fault_law == 2:
                thrust = two_rotor_collective(p, fx, fy, fz, zx, zy, zz, thrust)
                p1, p2, o, b1, b2, arm, arm_o = self._pairs[mode - 1]
                fm = self.motors
                eff = 1.0 - alpha if mode_in > 4 else 0.0  # what is left of the isolated rotor
                t_a = arm_o * (fm[o] - eff * fm[mode - 1])  # it sits opposite o: arm -arm_o
                tau_b, tau_a = two_rotor_torques(p, self._dt, mode, phi, theta, psi, bx, by, bz,
                                                 pr, qr, rr, b1, b2, arm * (fm[p1] - fm[p2]),
                                                 t_a, mode_in > 4, h_rot)
                f = [0.0, 0.0, 0.0, 0.0]
                if mode_in > 4:
                    fo, fl = allocate_a(p.f_max, tau_a / arm_o, eff)
                    f[o], f[mode - 1] = fo, fl / eff  # what they give counts in the collective
                    thrust = max(thrust - fo - fl, 0.0)
                f[p1], f[p2] = allocate2(p.f_max, thrust, tau_b / arm)
                if mode_in <= 4 and self.given_up != mode:
                    # not flown, not yet given up for good: probed, so that its estimate is not
                    # frozen where it overshot (deviation 4)
                    f[mode - 1] = p.probe_thrust
            else:
                if p.fault_law == 0:
                    tx, ty = euler_torques(p, phi, theta, phid, thetad, psid, phi_d, theta_d,
                                           pr, qr, gx, gy)
                else:
                    tx, ty = reduced_torques(p, phi, theta, psi, bx, by, bz, pr, qr, rr, gx, gy)
                keep, mi = self._minv3[mode - 1]
                f = allocate3(keep, mi, p.f_max, thrust, tx, ty)
        y = self.y
        y[OUT.thrust_cmd:OUT.thrust_cmd + 4] = f
        y[OUT.mode] = mode_in
        y[OUT.eta_des:OUT.eta_des + 3] = [phi_d, theta_d, u[IN.yaw_ref] if mode == 0 else psi]

    def get_state(self) -> dict:
        return {"mode": self.mode, "given_up": self.given_up, "held": self.held,
                "alpha_f": self.alpha_f, "alarm_time": self.alarm_time, "integ": list(self.integ),
                "u": list(self.u), "y": list(self.y), "est": self.est, "rates": self.rates,
                "motors": list(self.motors), "att_ref": self.att_ref, "dt": self._dt,
                "acc": self.acc}

    def set_state(self, state: dict) -> None:
        self.mode = int(state["mode"])
        self.given_up = int(state["given_up"])
        self.held = int(state["held"])
        self.alpha_f = float(state["alpha_f"])
        self.alarm_time = float(state["alarm_time"])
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
