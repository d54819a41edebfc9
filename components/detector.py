"""Dual-observer rotor fault detector (paper eqs. 33-42, Tables 1-3).

Observer 1 (eq. 33) runs the model with the commanded thrusts; its residues r = x - x_hat
(eq. 34) are checked against the adaptive bounds of eqs. (38)-(39) on the monitored states
(phi, theta, x, y, z; yaw excluded), and the in-bounds flag is smoothed by a moving average
(Table 3) into Flag1. Observer 2 (eq. 40) carries the estimated loss of effectiveness alpha_hat,
adapted by eq. (42); its moving average against a threshold gives Flag2. The decision follows
Table 1 with its pull-back; the isolated rotor is the largest alpha_hat once it passes
``isolation_threshold`` while the decision says fault, held until the decision returns to normal.

The detector sees only the measured state (C = I) and the thrust commands. It models the motors'
first-order lag and the thrust limits (both known airframe properties) so that the model thrust
F matches what healthy motors deliver; drag and rotor damping are known and also modelled, so the
disturbance gamma of eq. (32) holds only the unknown wind.

Sign of eq. (42): with x_bar = x - x_hat and alpha_tilde = alpha - alpha_hat the Lyapunov
derivative of eq. (43) cancels only for alpha_hat_dot = -rho F Lambda^T B^T Xi x_bar; the printed
``+`` raises the estimate of a healthy rotor. See docs/design.md.

The observers' model is the pure function :func:`rates` (rows 7..12 of eqs. 33 and 40 for given
rotor forces, with the trigonometry of the measured state from :func:`measured_terms`);
:func:`model_derivative` is the whole right-hand side, for the gain design and the tests; the
decision layer is :mod:`.decision`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from . import compiled
from .airframe import HUMMINGBIRD, ModelParams, state_vars
from .decision import Window, decide
from .errors import ParameterError, StepError
from .interface import Component, Var, layout, vector
from .params import param
from .rigidbody import (PITCH_SIGN, ROLL_SIGN, YAW_SIGN, BodyConstants, body_constants,
                        body_z_axis)
from .sensors import IDEAL, MOCAP, OUTDOOR
from .units import derived_unit

try:
    from .detector_gains import DEFAULT as _DEFAULT_GAINS, GAINS
except ImportError:  # the gains module is being generated (``quadfdi design``)
    _ZERO = tuple((0.0,) * 12 for _ in range(12))
    GAINS = {"mocap": {"poles": (0.0,) * 12, "L": _ZERO, "Xi": _ZERO, "noise_gain": _ZERO}}
    _DEFAULT_GAINS = "mocap"
_G = GAINS[_DEFAULT_GAINS]

__all__ = ["DetectorParams", "FaultDetector", "DEFAULT_DETECTOR", "MONITORED", "STATE_UNITS",
           "decide", "residue_sigmas", "PROFILES",
           "measured_terms", "rates",
           "model_derivative", "IN", "OUT"]

#: the residues that enter Flag1: phi, theta, x, y, z as in Table 2 (the yaw residue is
#: excluded, paper §5.1), and the roll and pitch rates (under noise the first to see a lost rotor)
MONITORED = (1, 1, 0, 1, 1, 1, 1, 1, 0, 0, 0, 0)
#: the paper's residues only (the noise-free profile)
MONITORED_PAPER = (1, 1, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0)
_K_ANG = (1.0, 0.05, 0.0004)
_K_POS = (1.0, 0.05, 0.002)


_K_RATE = (1.0, 0.05, 0.0)  # the rates as the angles, their offset from the noise floor only
#: the unit of each state of eq. (31): rad, m, rad/s, m/s
STATE_UNITS = tuple(v.unit for v in state_vars())
# L maps the output error (x_j) onto the rate of the estimate (x_i / s); Xi is scaled so that
# eq. (42), alpha_dot = -rho_alpha F (B Lambda)^T Xi x_bar, holds with rho_alpha in 1/(N.s) and
# B Lambda in (x_i / s) / N: Xi x_bar is in N.s / x_i
_L_UNITS = tuple(tuple(derived_unit((ui, 1), ("s", -1), (uj, -1)) for uj in STATE_UNITS)
                 for ui in STATE_UNITS)
_XI_UNITS = tuple(tuple(derived_unit(("N", 1), ("s", 1), (ui, -1), (uj, -1))
                        for uj in STATE_UNITS) for ui in STATE_UNITS)
# the variance of residue i per unit variance of measurement j
_NOISE_UNITS = tuple(tuple(derived_unit((ui, 2), (uj, -2)) for uj in STATE_UNITS)
                     for ui in STATE_UNITS)


def _table2(k: int) -> tuple:
    return tuple(_K_ANG[k] if i < 3 else (_K_POS[k] if i < 6 else _K_RATE[k])
                 for i in range(12))


@dataclass(frozen=True)
class DetectorParams(ModelParams):
    """Model values (defaults: the plant's airframe), observer gains and the decision tuning."""

    tau_up: float = param(HUMMINGBIRD.tau_up, "s", "motor time constant, rising (0: none)", 0.0)
    tau_down: float = param(HUMMINGBIRD.tau_down, "s", "motor time constant, falling", 0.0)
    L: tuple = param(_G["L"], _L_UNITS, "observer gain L (12 x 12; from `quadfdi design`)",
                     -1e7, 1e7)
    Xi: tuple = param(_G["Xi"], _XI_UNITS, "Lyapunov matrix Xi of A_o (12 x 12; from "
                      "`quadfdi design`)", -1e7, 1e7)
    noise_gain: tuple = param(_G["noise_gain"], _NOISE_UNITS, "residue variance per unit "
                              "measurement variance (12 x 12, of L; from `quadfdi design`)", 0.0,
                              1e9)
    # eqs. (38)-(39), Table 2
    monitor: tuple = param(MONITORED, "", "1 where a residue enters Flag1 (x_1..x_12)", 0, 1,
                           type="Integer")
    K_u1: tuple = param(_table2(0), "1", "upper bound gain K_u1 per state", -100.0, 100.0)
    K_u2: tuple = param(_table2(1), "1", "upper bound gain K_u2 per state", -100.0, 100.0)
    K_u3: tuple = param(_table2(2), STATE_UNITS, "upper bound offset K_u3 per state", 0.0)
    K_l1: tuple = param(_table2(0), "1", "lower bound gain K_l1 per state", -100.0, 100.0)
    K_l2: tuple = param(_table2(1), "1", "lower bound gain K_l2 per state", -100.0, 100.0)
    K_l3: tuple = param(_table2(2), STATE_UNITS, "lower bound offset K_l3 per state", 0.0)
    T_bound: float = param(0.015, "s", "window T of the adaptive bounds", 0.0, 10.0, lo_open=True)
    # Table 3
    window1: float = param(0.01, "s", "moving window of the residue flag", 0.0, 10.0, lo_open=True)
    threshold1: float = param(0.5, "1", "Flag1 is 0 when the in-bounds average falls below", 0.0, 1.0)
    window2: float = param(0.1, "s", "moving window of the loss estimates", 0.0, 10.0, lo_open=True)
    threshold2: float = param(0.7, "1", "Flag2 is 0 when an averaged estimate exceeds", 0.0, 1.0)
    # eq. (42)
    rho_alpha: float = param(200.0, "1/(N.s)", "adaptation gain rho_alpha", 0.0)
    f_norm: float = param(1.756, "N", "thrust above which the adaptation gain stops growing "
                          "(normalized gradient)", 0.0, lo_open=True)
    w_translation: float = param(1.0, "1", "weight of the translational rows of B(x) Lambda in "
                                 "eq. (42) (0: the torques alone)", 0.0, 1.0)
    # Table 1 and isolation
    pullback: float = param(0.5, "s", "both flags normal this long clears the decision", 0.0)
    isolation_threshold: float = param(0.65, "1", "alpha_hat that isolates a rotor (when it "
                                       "leads the others by isolation_margin)", 0.0, 1.0,
                                       lo_open=True)
    isolation_margin: float = param(0.3, "1", "lead of the isolated rotor's alpha_hat over every "
                                    "other rotor's", 0.0, 1.0)
    # the sensor specification (never the noise realization): noise floors and the delay
    sigma_eta: tuple = param(MOCAP.sigma_eta, "rad", "specified noise of the measured Euler "
                             "angles", 0.0, 1.0)
    sigma_pos: tuple = param(MOCAP.sigma_pos, "m", "specified noise of the measured position",
                             0.0, 100.0)
    sigma_eta_dot: tuple = param(MOCAP.sigma_eta_dot, "rad/s", "specified noise of the measured "
                                 "Euler rates", 0.0, 10.0)
    sigma_vel: tuple = param(MOCAP.sigma_vel, "m/s", "specified noise of the measured velocity",
                             0.0, 10.0)
    k_noise: float = param(4.0, "1", "noise floor of the bounds: K_3 >= k_noise times the "
                           "residue's standard deviation", 0.0, 100.0)
    measurement_delay: int = param(1, "", "steps by which the measurement lags the thrust "
                                   "command input (the sensors' latency + 1 in a Jacobi loop)",
                                   0, 1000, type="Integer")


DEFAULT_DETECTOR = DetectorParams()


def _profile(name: str, sensors, **values) -> DetectorParams:
    g = GAINS.get(name, _G)
    return dataclasses.replace(DEFAULT_DETECTOR, L=g["L"], Xi=g["Xi"], noise_gain=g["noise_gain"],
                               sigma_eta=sensors.sigma_eta, sigma_pos=sensors.sigma_pos,
                               sigma_eta_dot=sensors.sigma_eta_dot, sigma_vel=sensors.sigma_vel,
                               **values)


#: the detector for each sensor profile (``ssp/detector_<name>.ssv``), told that profile's noise:
#: ``ideal`` is the noise-free design (fast poles, the paper's residues, no noise floor),
#: ``mocap`` the default, ``outdoor`` with a slow translation block whose rows do not enter eq. (42)
PROFILES = {
    "ideal": _profile("ideal", IDEAL, monitor=MONITORED_PAPER, rho_alpha=600.0, k_noise=0.0),
    "mocap": DEFAULT_DETECTOR,
    "outdoor": _profile("outdoor", OUTDOOR, w_translation=0.0, k_noise=3.0),
}

_IN = (state_vars("measured")
       + vector("thrust_cmd", 4, "N", "thrust command of rotor {i}"))
_OUT = (vector("residual", 12, STATE_UNITS,
               "residue r_{i} = x_{i} - x_hat_{i} of observer 1 (eq. 34)")
        + vector("bound_upper", 12, STATE_UNITS,
                 "adaptive upper bound of residue {i} (eq. 38; 0 if unmonitored)")
        + vector("bound_lower", 12, STATE_UNITS,
                 "adaptive lower bound of residue {i} (eq. 39; 0 if unmonitored)")
        + vector("alpha_hat", 4, "1", "estimated loss of effectiveness of rotor {i} (eq. 42)")
        + vector("alpha_hat_ma", 4, "1", "moving average of alpha_hat {i} (Table 3)")
        + (Var("flag1", "", "residue flag (1 normal, 0 fault)", "Integer", 1),
           Var("flag2", "", "estimate flag (1 normal, 0 fault)", "Integer", 1),
           Var("fault", "", "decision of Table 1 (1 fault)", "Integer", 0),
           Var("rotor", "", "isolated rotor (0 none, 1..4)", "Integer", 0)))

#: index constants of the inputs and outputs
IN, OUT = layout(_IN), layout(_OUT)
_NX = 12  # the measured state: the first 12 inputs


def measured_terms(x) -> tuple:
    """The trigonometry of B(x) at the measured state ``x`` (eq. 32): (sin phi, cos phi,
    cos theta, tan theta, body z axis in NED)."""
    sp, cp = math.sin(x[0]), math.cos(x[0])
    ct = math.cos(x[1])
    tt = math.sin(x[1]) / ct
    zx, zy, zz = body_z_axis(x[0], x[1], x[2])
    return (sp, cp, ct, tt, zx, zy, zz)


def residue_sigmas(p: "DetectorParams") -> list[float]:
    """The standard deviation of each residue of observer 1 for white measurement noise of the
    specified sigmas: var r_i = sigma_i^2 + sum_j G_ij sigma_j^2, with G = ``noise_gain`` the
    observer's noise gains from the design (``quadfdi design``: the discrete Lyapunov equation of
    the estimate's error at the design step)."""
    sig = [*p.sigma_eta, *p.sigma_pos, *p.sigma_eta_dot, *p.sigma_vel]
    noise = p.noise_gain
    return [math.sqrt(sig[i] ** 2 + sum(noise[i][j] * sig[j] ** 2 for j in range(12)))
            for i in range(12)]


def spin_momentum(f, c: BodyConstants) -> float:
    """The rotors' net spin momentum about body z, kg m^2/s, for rotor thrusts ``f`` (N)."""
    h = 0.0
    for i in range(4):
        h -= YAW_SIGN[i] * c.ip_kf * math.sqrt(max(f[i], 0.0))
    return h


def rates(xh, bx, w, h_rot: float, c: BodyConstants) -> list:
    """Rows 7..12 of A x_hat + h(x_hat) + B(x) Lambda w (eqs. 32, 33, 40) for rotor forces
    ``w`` (N); ``bx`` is :func:`measured_terms` of the measured state, ``h_rot`` the rotors'
    spin momentum."""
    jx, jy, jz = c.jx, c.jy, c.jz
    sp, cp, ct, tt, zx, zy, zz = bx
    w1, w2, w3, w4 = w
    # B(x) Lambda w: the torque through H(x) J^-1, the thrust along the body axis
    a = (w2 + w3 - w1 - w4) * c.l_w / jx
    b = (w1 + w2 - w3 - w4) * c.l_l / jy
    d = (w2 - w1 + w4 - w3) * c.mu / jz
    sb = sp * b + cp * d
    inv_m = c.inv_m
    thrust = (w1 + w2 + w3 + w4) * inv_m
    # h(x_hat): H_dot omega - H J^-1 (P + D_eta omega), gravity and drag
    phi, theta = xh[0], xh[1]
    phid, thetad, psid = xh[6], xh[7], xh[8]
    hsp, hcp = math.sin(phi), math.cos(phi)
    hst, hct = math.sin(theta), math.cos(theta)
    htt = hst / hct
    pr = phid - hst * psid
    qr = hcp * thetad + hsp * hct * psid
    rr = -hsp * thetad + hcp * hct * psid
    e = -(qr * rr * (jz - jy) + qr * h_rot + c.drag_p * pr) / jx
    f = -(pr * rr * (jx - jz) - pr * h_rot + c.drag_q * qr) / jy
    g = -(pr * qr * (jy - jx) + c.drag_r * rr) / jz
    hb = hsp * f + hcp * g
    return [phid * thetad * htt + thetad * psid / hct + e + hb * htt + a + sb * tt,
            -phid * psid * hct + hcp * f - hsp * g + cp * b - sp * d,
            phid * thetad / hct + thetad * psid * htt + hb / hct + sb / ct,
            -c.drag_x * xh[9] * inv_m - thrust * zx,
            -c.drag_y * xh[10] * inv_m - thrust * zy,
            c.g - c.drag_z * xh[11] * inv_m - thrust * zz]


def model_derivative(xh, x, f, alpha_hat, c: BodyConstants) -> list:
    """A x_hat + h(x_hat) + B(x) Lambda (I - alpha_hat) F without the L term (eqs. 33, 40):
    the observers' model at estimate ``xh`` and measurement ``x`` for model thrusts ``f``."""
    w = [(1.0 - a) * fi for a, fi in zip(alpha_hat, f)]
    return list(xh[6:12]) + rates(xh, measured_terms(x), w, spin_momentum(f, c), c)


def _sparse(m) -> tuple:
    """Nonzero entries of a 12 x 12 matrix as (row, col, value) triples."""
    return tuple((i, j, v) for i, row in enumerate(m) for j, v in enumerate(row) if v != 0.0)


def _rows(triples) -> tuple:
    """(row, ((col, value), ...)) per row of (row, col, value) triples, in their order."""
    rows: dict[int, list] = {}
    for i, j, v in triples:
        rows.setdefault(i, []).append((j, v))
    return tuple((i, tuple(r)) for i, r in rows.items())


class FaultDetector(Component):
    """See the module docstring. Inputs at t (state, commands) update the observers to t + dt."""

    NAME = "detector"
    INPUTS = _IN
    OUTPUTS = _OUT
    PROFILES = PROFILES
    # before the first step the observers sit on the measurement: zero residues and bounds,
    # no estimate, flags normal, whatever the inputs and parameters
    INITIAL_DEPENDENCIES = {"*": ()}

    @classmethod
    def default_params(cls) -> DetectorParams:
        return DEFAULT_DETECTOR

    def __init__(self, params: DetectorParams | None = None):
        super().__init__(params)
        p = self.params
        if not any(v for row in p.L for v in row):
            raise ParameterError("L", "all zero", "the gain from `quadfdi design`", self.NAME)
        self.c = body_constants(p)
        self._Ls = _sparse(p.L)
        # only the rate rows of Xi x_bar enter eq. (42): B(x) Lambda has no angle/position rows
        self._Xis = tuple(e for e in _sparse(p.Xi) if e[0] >= 6)
        self._L_rows, self._Xi_rows = _rows(self._Ls), _rows(self._Xis)
        self._rotor_k = tuple((ROLL_SIGN[i] * p.l_w / p.J_x, PITCH_SIGN[i] * p.l_l / p.J_y,
                               YAW_SIGN[i] * p.mu / p.J_z) for i in range(4))
        self._mon = tuple(i for i in range(12) if p.monitor[i])
        floor = [p.k_noise * sd for sd in residue_sigmas(p)]
        self._K3u = [max(k, f) for k, f in zip(p.K_u3, floor)]
        self._K3l = [max(k, f) for k, f in zip(p.K_l3, floor)]
        # what the compiled twins take (compiled.py)
        self._flat = compiled.detector_constants(p, self.c, self._rotor_k)
        self._L_flat, self._Xi_flat = (compiled.sparse_rows(self._L_rows),
                                       compiled.sparse_rows(self._Xi_rows))
        self._bounds_flat = compiled.bounds_gains(self._mon, p, self._K3u, self._K3l)
        self._dt = None
        self.reset()

    # --- life cycle ------------------------------------------------------------------------
    def reset(self) -> None:
        p = self.params
        x = list(self.u[IN.eta:IN.eta + _NX])
        self.xh1 = list(x)
        self.xh2 = list(x)
        hover = p.mass * p.g / 4.0
        self.F = [hover] * 4
        self.alpha = [0.0] * 4
        self.fault = 0
        self.rotor = 0
        self.normal_time = 0.0
        self.flag1 = 1
        self.flag2 = 1
        self._windows = None
        self._cmds = None  # the last measurement_delay thrust commands, oldest first
        self.y = [0.0] * OUT.flag1 + [1, 1, 0, 0]

    def update_outputs(self) -> None:
        """Before the first step the observers start on the measurement (zero residue)."""
        if self._windows is None:
            self.xh1 = list(self.u[IN.eta:IN.eta + _NX])
            self.xh2 = list(self.u[IN.eta:IN.eta + _NX])

    def _make_windows(self, dt: float):
        p = self.params
        nb = max(1, int(round(p.T_bound / dt)))
        n1 = max(1, int(round(p.window1 / dt)))
        n2 = max(1, int(round(p.window2 / dt)))
        return {
            "r": [Window(nb, 0.0) for _ in self._mon],   # (1/T) int r
            "d": [Window(nb, 0.0) for _ in self._mon],   # (1/T) int (r - mean r)
            "f1": Window(n1, 1.0),
            "a": [Window(n2, 0.0) for _ in range(4)],
        }

    def _observe(self, xh, x, dxm, dt):
        """One update of an observer: model derivative plus L (y - y_hat), second order in dt."""
        e = [a - b for a, b in zip(x, xh)]
        d = list(dxm)
        for i, row in self._L_rows:  # d += L e, each row summed in column order
            acc = d[i]
            for j, v in row:
                acc += v * e[j]
            d[i] = acc
        h2 = 0.5 * dt * dt
        return ([xh[k] + dt * d[k] + h2 * d[k + 6] for k in range(6)]
                + [xh[k] + dt * d[k] for k in range(6, 12)])

    def step(self, t: float, dt: float) -> None:
        p = self.params
        c = self.c
        u = self.u
        if self._dt is None:
            self._dt = dt
            self._windows = self._make_windows(dt)
            self._cmds = [list(u[IN.thrust_cmd:IN.thrust_cmd + 4])] * p.measurement_delay
        elif abs(dt - self._dt) > 1e-6 * self._dt:
            # a master on a nanosecond clock hands steps that differ from the first by ulps
            raise StepError("communication step size", dt,
                            f"constant ({self._dt} s) for the moving windows", self.NAME)
        x = u[IN.eta:IN.eta + _NX]
        fmax = p.f_max
        # the commands that acted over the interval the measurement belongs to
        cmds = u[IN.thrust_cmd:IN.thrust_cmd + 4]
        if self._cmds:
            self._cmds.append(cmds)
            cmds = self._cmds.pop(0)
        if compiled.NATIVE:  # the same arithmetic as below, in C (components/_native.c)
            self.F, r, xh1, xh2, alpha = compiled.twins.detector_observe(
                x, cmds, self.F, self.alpha, self.xh1, self.xh2, dt, self._flat, self._L_flat,
                self._Xi_flat)
            self._decide(dt, r)
            self.xh1, self.xh2, self.alpha = xh1, xh2, alpha
            return
        # model thrust: the commands through the motors' lag; its mean over the step drives the model
        fmean = []
        for i in range(4):
            cmd = min(max(cmds[i], 0.0), fmax)
            f0 = self.F[i]
            tau = p.tau_up if cmd > f0 else p.tau_down
            if tau > 0.0:
                k = math.exp(-dt / tau)
                self.F[i] = cmd + (f0 - cmd) * k
                fmean.append(cmd + (f0 - cmd) * tau / dt * (1.0 - k))
            else:
                self.F[i] = cmd
                fmean.append(cmd)
        # B(x) of eq. (32) at the measurement: its trigonometry once for both observers
        bx = measured_terms(x)
        sp, cp, ct, tt, zx, zy, zz = bx
        h_rot = spin_momentum(fmean, c)
        # observer 1, eq. (33), and observer 2, eq. (40)
        w2 = [(1.0 - a) * f for a, f in zip(self.alpha, fmean)]
        d1 = self.xh1[6:12] + rates(self.xh1, bx, fmean, h_rot, c)
        d2 = self.xh2[6:12] + rates(self.xh2, bx, w2, h_rot, c)
        # eq. (42) with the sign that makes eq. (43) hold; estimates projected onto [0, 1].
        # grad_i = c_i . (Xi x_bar)_rates, c_i the rotor's column of B(x) Lambda:
        # H (s_x l_w / J_x, s_y l_l / J_y, sigma mu / J_z) on the Euler rows, -z/m on velocity
        xbar = [a - b for a, b in zip(x, self.xh2)]
        xi = [0.0] * 12
        for i, row in self._Xi_rows:
            acc = 0.0
            for j, v in row:
                acc += v * xbar[j]
            xi[i] = acc
        g0 = xi[6]
        g1 = sp * tt * xi[6] + cp * xi[7] + sp / ct * xi[8]
        g2 = cp * tt * xi[6] - sp * xi[7] + cp / ct * xi[8]
        gv = -(zx * xi[9] + zy * xi[10] + zz * xi[11]) * c.inv_m
        gv *= p.w_translation
        gain = dt * p.rho_alpha
        fn = p.f_norm
        alpha = []
        for (ka, kb, kc), f, a in zip(self._rotor_k, fmean, self.alpha):
            grad = ka * g0 + kb * g1 + kc * g2 + gv
            a = a - gain * f / (1.0 + (f / fn) ** 2) * grad
            alpha.append(0.0 if a < 0.0 else (1.0 if a > 1.0 else a))
        # residues and decision at t (measurement and estimate of the same instant), then update
        self._decide(dt, [a - b for a, b in zip(x, self.xh1)])
        self.xh1 = self._observe(self.xh1, x, d1, dt)
        self.xh2 = self._observe(self.xh2, x, d2, dt)
        self.alpha = alpha

    def _decide(self, dt: float, r: list) -> None:
        p = self.params
        w = self._windows
        if compiled.NATIVE:  # the same windows and bounds in C (components/_native.c)
            upper, lower, self.flag1, alpha_ma, self.flag2 = compiled.twins.detector_bounds(
                r, w["r"], w["d"], self._bounds_flat, w["f1"], p.threshold1, self.alpha,
                w["a"], p.threshold2)
        else:
            upper, lower, alpha_ma = self._bounds(p, w, r)
        self.fault, self.rotor, self.normal_time, cleared = decide(
            self.fault, self.rotor, self.normal_time, self.flag1, self.flag2, self.alpha, dt,
            p.pullback, p.isolation_threshold, p.isolation_margin)
        if cleared:
            w["f1"] = Window(w["f1"].n, 1.0)  # "reset Flag1 = Flag2 = 1"
        self.y = (r + upper + lower + list(self.alpha) + alpha_ma
                  + [self.flag1, self.flag2, self.fault, self.rotor])

    def _bounds(self, p, w, r) -> tuple:
        """The adaptive bounds (eqs. 38-39) of the monitored residues, Flag1 and Flag2:
        ``(upper, lower, alpha_ma)``, the flags set."""
        upper = [0.0] * 12
        lower = [0.0] * 12
        inside = 1
        ku1, ku2, kl1, kl2 = p.K_u1, p.K_u2, p.K_l1, p.K_l2
        k3u, k3l = self._K3u, self._K3l
        for wr, wd, i in zip(w["r"], w["d"], self._mon):
            ri = r[i]
            mean = wr.push(ri)                          # (1/T) int_{t-T}^t r
            dev = wd.push(ri - mean)                    # (1/T) int (r - (1/T) int r)
            up = upper[i] = ku1[i] * mean + ku2[i] * dev + k3u[i]   # eq. (38)
            lo = lower[i] = kl1[i] * mean + kl2[i] * dev - k3l[i]   # eq. (39)
            if not lo <= ri <= up:
                inside = 0
        self.flag1 = 1 if w["f1"].push(inside) >= p.threshold1 else 0
        alpha_ma = [wa.push(a) for wa, a in zip(w["a"], self.alpha)]
        self.flag2 = 0 if max(alpha_ma) > p.threshold2 else 1
        return upper, lower, alpha_ma

    def get_state(self) -> dict:
        w = self._windows
        return {
            "u": list(self.u), "y": list(self.y), "xh1": list(self.xh1), "xh2": list(self.xh2),
            "F": list(self.F), "alpha": list(self.alpha), "fault": self.fault,
            "rotor": self.rotor, "normal_time": self.normal_time, "flag1": self.flag1,
            "flag2": self.flag2, "dt": self._dt, "cmds": self._cmds,
            "windows": None if w is None else {
                "r": [x.state() for x in w["r"]], "d": [x.state() for x in w["d"]],
                "f1": w["f1"].state(), "a": [x.state() for x in w["a"]]},
        }

    def set_state(self, s: dict) -> None:
        self.u = [float(v) for v in s["u"]]
        self.y = [float(v) if i < OUT.flag1 else int(v) for i, v in enumerate(s["y"])]
        self.xh1 = [float(v) for v in s["xh1"]]
        self.xh2 = [float(v) for v in s["xh2"]]
        self.F = [float(v) for v in s["F"]]
        self.alpha = [float(v) for v in s["alpha"]]
        self.fault, self.rotor = int(s["fault"]), int(s["rotor"])
        self.normal_time = float(s["normal_time"])
        self.flag1, self.flag2 = int(s["flag1"]), int(s["flag2"])
        self._dt = s["dt"]
        self._cmds = None if s["cmds"] is None else [[float(v) for v in c] for c in s["cmds"]]
        w = s["windows"]
        self._windows = None if w is None else {
            "r": [Window.from_state(x) for x in w["r"]],
            "d": [Window.from_state(x) for x in w["d"]],
            "f1": Window.from_state(w["f1"]),
            "a": [Window.from_state(x) for x in w["a"]]}
