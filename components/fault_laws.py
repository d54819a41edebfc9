"""The controller's attitude laws in fault mode, as pure functions of the controller's
parameters ``p`` and the measured state (the stateful part, the motor model and the mode, is in
:mod:`.controller`).

* :func:`two_rotor_torques` (``fault_law`` 2, the default): two-rotor flight, the LQR on the
  thrust axis of ``orchestrator/design.fault_model`` scheduled on the yaw rate, with the gains of
  :mod:`.controller_gains` (over the spin-up after a loss, those of the finite-horizon LQR along
  it; Mueller & D'Andrea, "Relaxed hover solutions for multicopters", IJRR 2016);
* :func:`reduced_torques` (``fault_law`` 1): reduced-attitude SMC of the thrust direction (the
  paper's ref. [37]);
* :func:`euler_torques` (``fault_law`` 0): the paper's eq. (22) on roll and pitch only.
"""
from __future__ import annotations

import math

from .controller_gains import DEGRADED as DEGRADED_GAINS, GAINS as FAULT_GAINS
from .rigidbody import YAW_SIGN, body_rates, hdot_omega

__all__ = ["sig", "two_rotor_torques", "two_rotor_collective", "fault_gain_weight",
           "reduced_torques", "euler_torques", "axis_in_body", "predict", "interp_row"]


def sig(s: float, eps: float) -> float:
    """The sigmoid of eq. (16): s / (|s| + eps)."""
    return s / (abs(s) + eps)


def axis_in_body(phi, theta, psi, bx, by, bz):
    """The NED vector (bx, by, bz) in body coordinates: E_R_B^T b (eq. 1)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    return (cs * ct * bx + ss * ct * by - st * bz,
            (cs * st * sp - ss * cp) * bx + (ss * st * sp + cs * cp) * by + ct * sp * bz,
            (cs * st * cp + ss * sp) * bx + (ss * st * cp - cs * sp) * by + ct * cp * bz)


def predict(na, nb, wa, wb, t_a, t_b, r, h, jx, jy, jz, tau):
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


def interp_row(table, r: float):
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


def two_rotor_torques(p, dt, mode, phi, theta, psi, bx, by, bz, pr, qr, rr, b1, b2, t_b, t_a,
                      degraded=False, h_rot=0.0):
    """Two-rotor attitude law: the LQR of ``orchestrator/design.fault_model`` on (n_a, n_b,
    omega_a, omega_b, T_b, T_a), scheduled on the measured yaw rate; T_b and T_a are the
    torques of the pair and of the opposite rotor as the motor model has them; returns the
    pair's torque command u_b and (``degraded``: a rotor with effectiveness left, flown with
    the ``DEGRADED`` gains) the torque command about a, u_a, N m (else 0).

    n is the desired thrust axis in body coordinates, b the pair's torque axis and
    a = (b_y, -b_x), so that (a, b, z) is right-handed; the gyroscopic
    coupling of the spinning body turns a rate about a into one about b, which the pair
    can then stop (Mueller & D'Andrea, relaxed hover, IJRR 2016)."""
    nx, ny, _ = axis_in_body(phi, theta, psi, bx, by, bz)
    na, nb = b2 * nx - b1 * ny, b1 * nx + b2 * ny
    wa, wb = b2 * pr - b1 * qr, b1 * pr + b2 * qr
    if p.latency_comp > 0 and dt > 0.0:
        na, nb, wa, wb = predict(na, nb, wa, wb, t_a, t_b, rr, h_rot, p.J_x, p.J_y, p.J_z,
                                 p.latency_comp * dt)
    table = (DEGRADED_GAINS if degraded else FAULT_GAINS)[YAW_SIGN[mode - 1]]
    k = interp_row(table, rr)
    u_b = -(k[1] * na + k[2] * nb + k[3] * wa + k[4] * wb + k[5] * t_b + k[6] * t_a)
    if not degraded:
        return u_b, 0.0
    return u_b, -(k[7] * na + k[8] * nb + k[9] * wa + k[10] * wb + k[11] * t_b + k[12] * t_a)


def two_rotor_collective(p, fx, fy, fz, zx, zy, zz, projected):
    """The pair's collective thrust, N, for the desired force (fx, fy, fz) (NED, N) and the body
    z axis (zx, zy, zz) (down, NED; ``projected``: the desired force projected on it, the
    normal mode's thrust): the T >= 0 that brings T z closest to the desired force with its
    vertical error weighted ``fault_vertical_weight`` times the horizontal one (at a tilt the
    pair cannot yet take back, the whole vertical force would push sideways too); with the
    weight 0, the vertical force first up to 60 deg of tilt, fading with z_z^2 beyond."""
    wv = p.fault_vertical_weight
    if wv > 0.0:
        return max(0.0, -(fx * zx + fy * zy + wv * fz * zz) / (zx * zx + zy * zy + wv * zz * zz))
    return max(projected, -fz / zz if zz >= 0.5 else -fz * max(zz, 0.0) * 4.0)


def fault_gain_weight(p, r: float) -> float:
    """How much of the fault-mode horizontal gains the outer loop flies on at the measured
    yaw rate ``r``: all of them up to ``fault_gain_spin``, none from ``fault_gain_spin +
    fault_gain_fade`` on (there the thrust axis' phase lag leaves them too little margin),
    linear between."""
    r = abs(r)
    if r <= p.fault_gain_spin:
        return 1.0
    if r >= p.fault_gain_spin + p.fault_gain_fade:
        return 0.0
    return (p.fault_gain_spin + p.fault_gain_fade - r) / p.fault_gain_fade


def reduced_torques(p, phi, theta, psi, bx, by, bz, pr, qr, rr, gx, gy):
    """Reduced-attitude SMC of the thrust direction (ref. [37])."""
    # desired axis in body coordinates: n = B_R_E b_d (R^T of eq. 1)
    nx, ny, nz = axis_in_body(phi, theta, psi, bx, by, bz)
    nz = max(nz, 0.2)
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
    wdx = pd_dot - lam * s1 - p.rho_red * sig(s1, p.eps_red)
    wdy = qd_dot - lam * s2 - p.rho_red * sig(s2, p.eps_red)
    return (p.J_x * wdx + gx + p.drag_p * pr, p.J_y * wdy + gy + p.drag_q * qr)


def euler_torques(p, phi, theta, phid, thetad, psid, phi_d, theta_d, pr, qr, gx, gy):
    """The paper's fault mode: eq. (22) on roll and pitch only, targets turning with yaw."""
    e1, e2 = phi - phi_d, theta - theta_d
    d1, d2 = psid * theta_d, -psid * phi_d
    ed1, ed2 = phid - d1, thetad - d2
    s1 = ed1 + p.lambda_att * e1
    s2 = ed2 + p.lambda_att * e2
    a1 = -psid * psid * phi_d - p.lambda_att * ed1 - p.rho_att * sig(s1, p.eps_att)
    a2 = -psid * psid * theta_d - p.lambda_att * ed2 - p.rho_att * sig(s2, p.eps_att)
    h1, h2, h3 = hdot_omega(phi, theta, phid, thetad, psid)
    # yaw released: its Euler acceleration is whatever it is; take the present one (h3)
    wdx, wdy, _ = body_rates(phi, theta, a1 - h1, a2 - h2, 0.0)
    return (p.J_x * wdx + gx + p.drag_p * pr, p.J_y * wdy + gy + p.drag_q * qr)
