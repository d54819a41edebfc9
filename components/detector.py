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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .base import Component, InputError, ParameterError, Var, param, vector
from .plant import HUMMINGBIRD, ModelParams
from .rigidbody import YAW_SIGN, body_rates, body_z_axis, gyro, h_times, hdot_omega

try:
    from . import detector_gains as _gains
    _L, _XI, _POLES = _gains.L, _gains.XI, _gains.POLES
except ImportError:  # first design run: the gains module is being generated
    _L = _XI = tuple((0.0,) * 12 for _ in range(12))
    _POLES = (0.0,) * 12

__all__ = ["DetectorParams", "FaultDetector", "DEFAULT_DETECTOR", "MONITORED", "decide"]

#: phi, theta, x, y, z (Table 2; the yaw residue is excluded, paper §5.1)
MONITORED = (1, 1, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0)
_K_ANG = (1.0, 0.05, 0.0004)
_K_POS = (1.0, 0.05, 0.002)


def _table2(k: int) -> tuple:
    return tuple(_K_ANG[k] if i < 3 else (_K_POS[k] if i < 6 else 0.0) for i in range(12))


@dataclass(frozen=True)
class DetectorParams(ModelParams):
    """Model values (defaults: the plant's airframe), observer gains and the decision tuning."""

    tau_up: float = param(HUMMINGBIRD.tau_up, "s", "motor time constant, rising (0: none)", 0.0)
    tau_down: float = param(HUMMINGBIRD.tau_down, "s", "motor time constant, falling", 0.0)
    L: tuple = param(_L, "1/s", "observer gain L (12 x 12; from `quadfdi design`)", -1e7, 1e7)
    Xi: tuple = param(_XI, "", "Lyapunov matrix Xi of A_o (12 x 12; from `quadfdi design`)",
                      -1e7, 1e7)
    # eqs. (38)-(39), Table 2
    monitor: tuple = param(MONITORED, "", "1 where a residue enters Flag1 (x_1..x_12)", 0, 1,
                           type="Integer")
    K_u1: tuple = param(_table2(0), "1", "upper bound gain K_u1 per state", -100.0, 100.0)
    K_u2: tuple = param(_table2(1), "1", "upper bound gain K_u2 per state", -100.0, 100.0)
    K_u3: tuple = param(_table2(2), "", "upper bound offset K_u3 per state (state's unit)", 0.0)
    K_l1: tuple = param(_table2(0), "1", "lower bound gain K_l1 per state", -100.0, 100.0)
    K_l2: tuple = param(_table2(1), "1", "lower bound gain K_l2 per state", -100.0, 100.0)
    K_l3: tuple = param(_table2(2), "", "lower bound offset K_l3 per state (state's unit)", 0.0)
    T_bound: float = param(0.015, "s", "window T of the adaptive bounds", 0.0, 10.0, lo_open=True)
    # Table 3
    window1: float = param(0.01, "s", "moving window of the residue flag", 0.0, 10.0, lo_open=True)
    threshold1: float = param(0.5, "1", "Flag1 is 0 when the in-bounds average falls below", 0.0, 1.0)
    window2: float = param(0.1, "s", "moving window of the loss estimates", 0.0, 10.0, lo_open=True)
    threshold2: float = param(0.7, "1", "Flag2 is 0 when an averaged estimate exceeds", 0.0, 1.0)
    # eq. (42)
    rho_alpha: float = param(600.0, "1/(N.s)", "adaptation gain rho_alpha", 0.0)
    f_norm: float = param(1.756, "N", "thrust above which the adaptation gain stops growing "
                          "(normalized gradient)", 0.0, lo_open=True)
    # Table 1 and isolation
    pullback: float = param(0.5, "s", "both flags normal this long clears the decision", 0.0)
    isolation_threshold: float = param(0.8, "1", "alpha_hat that isolates a rotor", 0.0, 1.0,
                                       lo_open=True)


DEFAULT_DETECTOR = DetectorParams()

_IN = (vector("eta", 3, "rad", "measured Euler angle {i}")
       + vector("pos", 3, "m", "measured position, NED component {i}")
       + vector("eta_dot", 3, "rad/s", "measured Euler rate {i}")
       + vector("vel", 3, "m/s", "measured velocity, NED component {i}")
       + vector("thrust_cmd", 4, "N", "thrust command of rotor {i}"))
_OUT = (vector("residual", 12, "", "residue r_{i} = x_{i} - x_hat_{i} of observer 1 (eq. 34)")
        + vector("bound_upper", 12, "", "adaptive upper bound of residue {i} (eq. 38; 0 if unmonitored)")
        + vector("bound_lower", 12, "", "adaptive lower bound of residue {i} (eq. 39; 0 if unmonitored)")
        + vector("alpha_hat", 4, "1", "estimated loss of effectiveness of rotor {i} (eq. 42)")
        + vector("alpha_hat_ma", 4, "1", "moving average of alpha_hat {i} (Table 3)")
        + (Var("flag1", "", "residue flag (1 normal, 0 fault)", "Integer", 1),
           Var("flag2", "", "estimate flag (1 normal, 0 fault)", "Integer", 1),
           Var("fault", "", "decision of Table 1 (1 fault)", "Integer", 0),
           Var("rotor", "", "isolated rotor (0 none, 1..4)", "Integer", 0)))

_O_ALPHA = 36
_O_ALPHA_MA = 40
_O_FLAG1 = 44


def _sparse(m) -> tuple:
    """Nonzero entries of a 12 x 12 matrix as (row, col, value) triples."""
    return tuple((i, j, v) for i, row in enumerate(m) for j, v in enumerate(row) if v != 0.0)


class _Window:
    """Moving average over the last n samples (a ring buffer with a running sum)."""

    __slots__ = ("buf", "pos", "total", "n")

    def __init__(self, n: int, fill: float):
        self.n = n
        self.buf = [fill] * n
        self.pos = 0
        self.total = fill * n

    def push(self, v: float) -> float:
        old = self.buf[self.pos]
        self.buf[self.pos] = v
        self.pos = (self.pos + 1) % self.n
        self.total += v - old
        return self.total / self.n

    def state(self) -> list:
        return [self.n, list(self.buf), self.pos, self.total]

    @classmethod
    def from_state(cls, s) -> "_Window":
        w = cls(int(s[0]), 0.0)
        w.buf = [float(v) for v in s[1]]
        w.pos = int(s[2])
        w.total = float(s[3])
        return w


def decide(fault: int, rotor: int, normal_time: float, flag1: int, flag2: int, alpha_hat,
           dt: float, pullback: float, isolation_threshold: float):
    """Table 1 and the isolation rule: the next (fault, rotor, normal_time, cleared).

    A flag at 0 sets the decision to fault; both flags at 1 for ``pullback`` seconds clear it
    (``cleared`` tells the caller to reset the flag history). While the decision says fault and
    no rotor is isolated yet, the rotor with the largest estimate is isolated once that estimate
    reaches ``isolation_threshold``; it stays isolated until the decision is cleared.
    """
    cleared = False
    if fault == 0:
        if flag1 == 0 or flag2 == 0:
            fault, normal_time = 1, 0.0
    elif flag1 == 1 and flag2 == 1:
        normal_time += dt
        if normal_time >= pullback - 1e-9 * dt:
            fault, rotor, normal_time, cleared = 0, 0, 0.0, True
    else:
        normal_time = 0.0
    if fault == 1 and rotor == 0:
        best = max(range(4), key=lambda i: alpha_hat[i])
        if alpha_hat[best] >= isolation_threshold:
            rotor = best + 1
    return fault, rotor, normal_time, cleared


class FaultDetector(Component):
    """See the module docstring. Inputs at t (state, commands) update the observers to t + dt."""

    NAME = "detector"
    INPUTS = _IN
    OUTPUTS = _OUT

    @classmethod
    def default_params(cls) -> DetectorParams:
        return DEFAULT_DETECTOR

    def __init__(self, params: DetectorParams | None = None, _design: bool = False):
        super().__init__(params)
        p = self.params
        if not _design and not any(v for row in p.L for v in row):
            raise ParameterError("L", "all zero", "the gain from `quadfdi design`", self.NAME)
        self._Ls = _sparse(p.L)
        # only the rate rows of Xi x_bar enter eq. (42): B(x) Lambda has no angle/position rows
        self._Xis = tuple(e for e in _sparse(p.Xi) if e[0] >= 6)
        self._J = (p.J_x, p.J_y, p.J_z)
        self._inv_m = 1.0 / p.mass
        self._ip_kf = p.I_rotor / math.sqrt(p.k_f)
        self._rotor_k = tuple(((-1.0, 1.0, 1.0, -1.0)[i] * p.l_w / p.J_x,
                               (1.0, 1.0, -1.0, -1.0)[i] * p.l_l / p.J_y,
                               YAW_SIGN[i] * p.mu / p.J_z) for i in range(4))
        self._mon = tuple(i for i in range(12) if p.monitor[i])
        self._dt = None
        self.reset()

    # --- model -----------------------------------------------------------------------------
    def _columns(self, x):
        """Per-rotor columns of B(x) Lambda (rows 7..12; eq. 32) at the measured state."""
        p = self.params
        phi, theta, psi = x[0], x[1], x[2]
        zx, zy, zz = body_z_axis(phi, theta, psi)
        m = p.mass
        cols = []
        for i in range(4):
            sx, sy = (-1.0, 1.0, 1.0, -1.0)[i], (1.0, 1.0, -1.0, -1.0)[i]
            a = h_times(phi, theta, sx * p.l_w / p.J_x, sy * p.l_l / p.J_y,
                        YAW_SIGN[i] * p.mu / p.J_z)
            cols.append((a[0], a[1], a[2], -zx / m, -zy / m, -zz / m))
        return cols

    def _h_rates(self, xh, fmodel):
        """Rows 7..12 of A x + h(x) (eq. 32) at the estimate: gyroscopic, damping, drag, g."""
        p = self.params
        phi, theta = xh[0], xh[1]
        phid, thetad, psid = xh[6], xh[7], xh[8]
        pr, qr, rr = body_rates(phi, theta, phid, thetad, psid)
        h_rot = 0.0
        for i in range(4):
            h_rot -= YAW_SIGN[i] * p.I_rotor * math.sqrt(max(fmodel[i], 0.0) / p.k_f)
        gx, gy, gz = gyro(pr, qr, rr, p.J_x, p.J_y, p.J_z, h_rot)
        b1, b2, b3 = h_times(phi, theta, -(gx + p.drag_pq * pr) / p.J_x,
                             -(gy + p.drag_pq * qr) / p.J_y, -(gz + p.drag_r * rr) / p.J_z)
        a1, a2, a3 = hdot_omega(phi, theta, phid, thetad, psid)
        m = p.mass
        return (a1 + b1, a2 + b2, a3 + b3,
                -p.drag_xy * xh[9] / m, -p.drag_xy * xh[10] / m, p.g - p.drag_z * xh[11] / m)

    def model_derivative(self, xh, x, fmodel, alpha_hat):
        """A x_hat + h(x_hat) + B(x) Lambda (I - alpha_hat) F, without the L term (eqs. 33, 40)."""
        cols = self._columns(x)
        h = self._h_rates(xh, fmodel)
        out = list(xh[6:12]) + list(h)
        for c, f, a in zip(cols, fmodel, alpha_hat):
            w = (1.0 - a) * f
            for k in range(6):
                out[6 + k] += c[k] * w
        return out

    # --- life cycle ------------------------------------------------------------------------
    def reset(self) -> None:
        p = self.params
        x = list(self.u[0:12])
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
        self.y = [0.0] * 36 + [0.0] * 8 + [1, 1, 0, 0]

    def update_outputs(self) -> None:
        """Before the first step the observers start on the measurement (zero residue)."""
        if self._windows is None:
            self.xh1 = list(self.u[0:12])
            self.xh2 = list(self.u[0:12])

    def _make_windows(self, dt: float):
        p = self.params
        nb = max(1, int(round(p.T_bound / dt)))
        n1 = max(1, int(round(p.window1 / dt)))
        n2 = max(1, int(round(p.window2 / dt)))
        return {
            "r": [_Window(nb, 0.0) for _ in self._mon],   # (1/T) int r
            "d": [_Window(nb, 0.0) for _ in self._mon],   # (1/T) int (r - mean r)
            "f1": _Window(n1, 1.0),
            "a": [_Window(n2, 0.0) for _ in range(4)],
        }

    def _rates(self, xh, bx, w, h_rot):
        """Rows 7..12 of A x_hat + h(x_hat) + B(x) Lambda w (eqs. 32, 33, 40) for rotor forces
        ``w`` (N); ``bx`` is the measured state's (sin phi, cos phi, cos theta, tan theta, body
        z axis). The same terms as :meth:`model_derivative`, written for the 1 ms loop."""
        p = self.params
        jx, jy, jz = self._J
        sp, cp, ct, tt, zx, zy, zz = bx
        w1, w2, w3, w4 = w
        # B(x) Lambda w: the torque through H(x) J^-1, the thrust along the body axis
        a = (w2 + w3 - w1 - w4) * p.l_w / jx
        b = (w1 + w2 - w3 - w4) * p.l_l / jy
        c = (w2 - w1 + w4 - w3) * p.mu / jz
        sb = sp * b + cp * c
        thrust = (w1 + w2 + w3 + w4) * self._inv_m
        # h(x_hat): H_dot omega - H J^-1 (P + D_eta omega), gravity and drag
        phi, theta = xh[0], xh[1]
        phid, thetad, psid = xh[6], xh[7], xh[8]
        hsp, hcp = math.sin(phi), math.cos(phi)
        hst, hct = math.sin(theta), math.cos(theta)
        htt = hst / hct
        pr = phid - hst * psid
        qr = hcp * thetad + hsp * hct * psid
        rr = -hsp * thetad + hcp * hct * psid
        e = -(qr * rr * (jz - jy) + qr * h_rot + p.drag_pq * pr) / jx
        f = -(pr * rr * (jx - jz) - pr * h_rot + p.drag_pq * qr) / jy
        g = -(pr * qr * (jy - jx) + p.drag_r * rr) / jz
        hb = hsp * f + hcp * g
        inv_m = self._inv_m
        return [phid * thetad * htt + thetad * psid / hct + e + hb * htt + a + sb * tt,
                -phid * psid * hct + hcp * f - hsp * g + cp * b - sp * c,
                phid * thetad / hct + thetad * psid * htt + hb / hct + sb / ct,
                -p.drag_xy * xh[9] * inv_m - thrust * zx,
                -p.drag_xy * xh[10] * inv_m - thrust * zy,
                p.g - p.drag_z * xh[11] * inv_m - thrust * zz]

    def _observe(self, xh, x, dxm, dt):
        """One update of an observer: model derivative plus L (y - y_hat), second order in dt."""
        e = [a - b for a, b in zip(x, xh)]
        d = list(dxm)
        for i, j, v in self._Ls:
            d[i] += v * e[j]
        h2 = 0.5 * dt * dt
        return ([xh[k] + dt * d[k] + h2 * d[k + 6] for k in range(6)]
                + [xh[k] + dt * d[k] for k in range(6, 12)])

    def step(self, t: float, dt: float) -> None:
        p = self.params
        if self._dt is None:
            self._dt = dt
            self._windows = self._make_windows(dt)
        elif abs(dt - self._dt) > 1e-6 * self._dt:
            # a master on a nanosecond clock hands steps that differ from the first by ulps
            raise InputError("communication step size", dt,
                             f"constant ({self._dt} s) for the moving windows", self.NAME)
        x = self.u[0:12]
        fmax = p.f_max
        # model thrust: the commands through the motors' lag; its mean over the step drives the model
        fmean = []
        for i in range(4):
            c = min(max(self.u[12 + i], 0.0), fmax)
            f0 = self.F[i]
            tau = p.tau_up if c > f0 else p.tau_down
            if tau > 0.0:
                k = math.exp(-dt / tau)
                self.F[i] = c + (f0 - c) * k
                fmean.append(c + (f0 - c) * tau / dt * (1.0 - k))
            else:
                self.F[i] = c
                fmean.append(c)
        # B(x) of eq. (32) at the measurement: its trigonometry once for both observers
        sp, cp = math.sin(x[0]), math.cos(x[0])
        ct = math.cos(x[1])
        tt = math.sin(x[1]) / ct
        zx, zy, zz = body_z_axis(x[0], x[1], x[2])
        bx = (sp, cp, ct, tt, zx, zy, zz)
        h_rot = 0.0
        for i in range(4):
            h_rot -= YAW_SIGN[i] * self._ip_kf * math.sqrt(max(fmean[i], 0.0))
        # observer 1, eq. (33), and observer 2, eq. (40)
        w2 = [(1.0 - a) * f for a, f in zip(self.alpha, fmean)]
        d1 = self.xh1[6:12] + self._rates(self.xh1, bx, fmean, h_rot)
        d2 = self.xh2[6:12] + self._rates(self.xh2, bx, w2, h_rot)
        # eq. (42) with the sign that makes eq. (43) hold; estimates projected onto [0, 1].
        # grad_i = c_i . (Xi x_bar)_rates, c_i the rotor's column of B(x) Lambda:
        # H (s_x l_w / J_x, s_y l_l / J_y, sigma mu / J_z) on the Euler rows, -z/m on velocity
        xbar = [a - b for a, b in zip(x, self.xh2)]
        xi = [0.0] * 12
        for i, j, v in self._Xis:
            xi[i] += v * xbar[j]
        g0 = xi[6]
        g1 = sp * tt * xi[6] + cp * xi[7] + sp / ct * xi[8]
        g2 = cp * tt * xi[6] - sp * xi[7] + cp / ct * xi[8]
        gv = -(zx * xi[9] + zy * xi[10] + zz * xi[11]) * self._inv_m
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
        upper = [0.0] * 12
        lower = [0.0] * 12
        inside = 1
        for n, i in enumerate(self._mon):
            mean = w["r"][n].push(r[i])                 # (1/T) int_{t-T}^t r
            dev = w["d"][n].push(r[i] - mean)           # (1/T) int (r - (1/T) int r)
            upper[i] = p.K_u1[i] * mean + p.K_u2[i] * dev + p.K_u3[i]   # eq. (38)
            lower[i] = p.K_l1[i] * mean + p.K_l2[i] * dev - p.K_l3[i]   # eq. (39)
            if not lower[i] <= r[i] <= upper[i]:
                inside = 0
        self.flag1 = 1 if w["f1"].push(inside) >= p.threshold1 else 0
        alpha_ma = [wa.push(a) for wa, a in zip(w["a"], self.alpha)]
        self.flag2 = 0 if max(alpha_ma) > p.threshold2 else 1
        self.fault, self.rotor, self.normal_time, cleared = decide(
            self.fault, self.rotor, self.normal_time, self.flag1, self.flag2, self.alpha, dt,
            p.pullback, p.isolation_threshold)
        if cleared:
            w["f1"] = _Window(w["f1"].n, 1.0)  # "reset Flag1 = Flag2 = 1"
        self.y = (r + upper + lower + list(self.alpha) + alpha_ma
                  + [self.flag1, self.flag2, self.fault, self.rotor])

    def get_state(self) -> dict:
        w = self._windows
        return {
            "u": list(self.u), "y": list(self.y), "xh1": list(self.xh1), "xh2": list(self.xh2),
            "F": list(self.F), "alpha": list(self.alpha), "fault": self.fault,
            "rotor": self.rotor, "normal_time": self.normal_time, "flag1": self.flag1,
            "flag2": self.flag2, "dt": self._dt,
            "windows": None if w is None else {
                "r": [x.state() for x in w["r"]], "d": [x.state() for x in w["d"]],
                "f1": w["f1"].state(), "a": [x.state() for x in w["a"]]},
        }

    def set_state(self, s: dict) -> None:
        self.u = [float(v) for v in s["u"]]
        self.y = [float(v) if i < _O_FLAG1 else int(v) for i, v in enumerate(s["y"])]
        self.xh1 = [float(v) for v in s["xh1"]]
        self.xh2 = [float(v) for v in s["xh2"]]
        self.F = [float(v) for v in s["F"]]
        self.alpha = [float(v) for v in s["alpha"]]
        self.fault, self.rotor = int(s["fault"]), int(s["rotor"])
        self.normal_time = float(s["normal_time"])
        self.flag1, self.flag2 = int(s["flag1"]), int(s["flag2"])
        self._dt = s["dt"]
        w = s["windows"]
        self._windows = None if w is None else {
            "r": [_Window.from_state(x) for x in w["r"]],
            "d": [_Window.from_state(x) for x in w["d"]],
            "f1": _Window.from_state(w["f1"]),
            "a": [_Window.from_state(x) for x in w["a"]]}
