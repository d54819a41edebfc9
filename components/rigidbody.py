"""Rigid-body kinematics and dynamics of the X quadrotor (paper eqs. 1-7), in plain floats.

Shared by the plant (which integrates them), the controller (which inverts them, eq. 22) and the
fault detector (whose observers copy them, eqs. 33 and 40). Frames: NED earth frame, body frame
x forward, y right, z down; 3-2-1 Euler angles (phi, theta, psi).

Rotor layout, read off eq. (4) (tau_eta): rotor 1 front-right, 2 front-left, 3 rear-left,
4 rear-right; rotors 2 and 4 give a positive yaw reaction torque (spin sign ``YAW_SIGN``).
"""
from __future__ import annotations

import math
from typing import NamedTuple

__all__ = [
    "BodyConstants",
    "body_constants",
    "YAW_SIGN",
    "ROLL_SIGN",
    "PITCH_SIGN",
    "body_rates",
    "hdot_omega",
    "h_times",
    "gyro",
    "rotor_momentum",
    "body_z_axis",
    "mixer",
]

class BodyConstants(NamedTuple):
    """The rigid body's constants as the dynamics use them (the plant's true ones, or the
    model the detector assumes): :func:`body_constants`."""

    inv_m: float        # 1/kg
    jx: float           # kg m^2, total inertia
    jy: float
    jz: float
    l_w: float          # m
    l_l: float          # m
    mu: float           # m
    drag_x: float       # N s/m
    drag_y: float
    drag_z: float
    drag_p: float       # N m s/rad
    drag_q: float
    drag_r: float
    g: float            # m/s^2
    ip_kf: float        # I_p / sqrt(k_f): a rotor's spin momentum per sqrt(N) of thrust


def body_constants(p) -> BodyConstants:
    """:class:`BodyConstants` of an airframe description ``p`` (``PlantParams`` or
    ``ModelParams``: anything with ``mass``, ``inertia``, ``l_w``, ``l_l``, ``mu``, the six
    drag coefficients, ``g``, ``I_rotor`` and ``k_f``)."""
    jx, jy, jz = p.inertia
    return BodyConstants(1.0 / p.mass, jx, jy, jz, p.l_w, p.l_l, p.mu, p.drag_x, p.drag_y,
                         p.drag_z, p.drag_p, p.drag_q, p.drag_r, p.g,
                         p.I_rotor / math.sqrt(p.k_f))


#: sign of each rotor's yaw reaction torque, eq. (4): tau_psi = (-f1 + f2 - f3 + f4) mu
YAW_SIGN = (-1.0, 1.0, -1.0, 1.0)
#: sign of each rotor's roll torque, eq. (4): tau_phi = (-f1 + f2 + f3 - f4) l_w
ROLL_SIGN = (-1.0, 1.0, 1.0, -1.0)
#: sign of each rotor's pitch torque, eq. (4): tau_theta = (f1 + f2 - f3 - f4) l_l
PITCH_SIGN = (1.0, 1.0, -1.0, -1.0)


def body_rates(phi: float, theta: float, phid: float, thetad: float, psid: float):
    """Body angular velocity (p, q, r), rad/s, from Euler rates: omega = H^-1 eta_dot (eq. 5)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return phid - st * psid, cp * thetad + sp * ct * psid, -sp * thetad + cp * ct * psid


def hdot_omega(phi: float, theta: float, phid: float, thetad: float, psid: float):
    """The term dH/dt * omega of eq. (6), rad/s^2, written in Euler rates.

    With q cos(phi) - r sin(phi) = theta_dot and q sin(phi) + r cos(phi) = psi_dot cos(theta) the
    product collapses to three short rows.
    """
    ct = math.cos(theta)
    tt = math.tan(theta)
    return (phid * thetad * tt + thetad * psid / ct,
            -phid * psid * ct,
            phid * thetad / ct + thetad * psid * tt)


def h_times(phi: float, theta: float, a: float, b: float, c: float):
    """H(phi, theta) @ (a, b, c), the matrix of eq. (5)."""
    sp, cp = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.tan(theta)
    return (a + (sp * b + cp * c) * tt,
            cp * b - sp * c,
            (sp * b + cp * c) / ct)


def gyro(p: float, q: float, r: float, jx: float, jy: float, jz: float, h_rotor: float):
    """P of eq. (4) for a diagonal total inertia: omega x J omega + omega x (0, 0, h_rotor).

    ``h_rotor`` is the rotors' net angular momentum about body z, kg m^2/s. The point-mass
    terms of eq. (4) (r_ci x m_p (omega x (omega x r_ci))) equal omega x J_pm omega and are
    folded into J; r_ct = 0 for the symmetric layout.
    """
    return (q * r * (jz - jy) + q * h_rotor,
            p * r * (jx - jz) - p * h_rotor,
            p * q * (jy - jx))


def rotor_momentum(thrusts, i_rotor: float, k_f: float, skip: int = 0) -> float:
    """The rotors' net spin momentum about body z, kg m^2/s, at the thrusts (N) of rotors 1..4,
    without rotor ``skip`` (1..4; 0: all four): each spins at sqrt(f / k_f) (eq. 4), its
    momentum counted against its yaw reaction."""
    h = 0.0
    for i in range(4):
        if i == skip - 1:
            continue
        h -= YAW_SIGN[i] * i_rotor * math.sqrt(max(thrusts[i], 0.0) / k_f)
    return h


def body_z_axis(phi: float, theta: float, psi: float):
    """Third column of E_R_B (3-2-1): the body z axis (down) in the NED frame."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    return cs * st * cp + ss * sp, ss * st * cp - cs * sp, ct * cp


def mixer(lw: float, ll: float, mu: float):
    """The 4x4 map from rotor thrusts to (total thrust T = -u, tau_phi, tau_theta, tau_psi).

    This is eq. (4) with T = f1 + f2 + f3 + f4. The paper's Lambda (eq. 32) has the pitch row with
    the opposite sign (-l_l, -l_l, l_l, l_l); that contradicts eq. (4) and Figure 1 (rotors 1, 2 at
    the heading side must pitch the nose up), so eq. (4) is used everywhere.
    """
    return ((1.0, 1.0, 1.0, 1.0),
            (-lw, lw, lw, -lw),
            (ll, ll, -ll, -ll),
            (-mu, mu, -mu, mu))
