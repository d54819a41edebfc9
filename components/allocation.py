"""Control allocation: rotor thrusts from a collective thrust and body torques (inverse of eq. 4).

Pure functions over the inverse mixer matrices, which :func:`inverse_mixers` computes once:

* :func:`allocate4` -- four rotors; when a rotor would leave [0, f_max] the yaw torque yields
  first, then the thrusts are clipped;
* :func:`allocate4_lowering` -- the same with the torques given by lowering rotors only (while a
  rotor may be lost but is not known);
* :func:`allocate3` -- three rotors for (thrust, roll, pitch) after one is given up, attitude
  before thrust (see its docstring);
* :func:`allocate_a` -- with a rotor flown on what is left of it, the torque about its
  diagonal from it or from the rotor opposite, whichever pushes the right way;
* :func:`allocate2` -- the two rotors of the other diagonal for (thrust, torque about the axis
  their differential thrust turns the body), attitude before thrust: two-rotor flight, the rotor
  opposite the lost one off (:func:`pair_axes`).
"""
from __future__ import annotations

import math
from fractions import Fraction

__all__ = ["inverse_mixers", "allocate4", "allocate4_lowering", "allocate3", "allocate2",
           "allocate_a", "pair_axes"]


def inverse_mixers(lw: float, ll: float, mu: float):
    """``(minv, minv3)``: the inverse of the 4x4 mixer of eq. (4) (rows: rotors; columns: T,
    tau_phi, tau_theta, tau_psi), and for each rotor that may be lost ``(kept rotors, 3x3
    inverse)`` of the map from the three kept thrusts to (T, tau_phi, tau_theta).

    Computed exactly (:func:`_exact_inverse`) and rounded once per entry, so the entries are
    the doubles nearest the true inverse of the given matrix, on any machine.
    """
    from .rigidbody import mixer

    m4 = mixer(lw, ll, mu)
    minv = _exact_inverse(m4)
    minv3 = []
    for lost in range(4):
        keep = tuple(i for i in range(4) if i != lost)
        minv3.append((keep, _exact_inverse([[m4[r][c] for c in keep] for r in range(3)])))
    return minv, tuple(minv3)


def _exact_inverse(m) -> tuple:
    """The inverse of the square matrix ``m`` (rows of floats) by Gauss-Jordan elimination in
    rational arithmetic: every float is a rational, so nothing is rounded until the result.
    ``ValueError`` for a singular matrix."""
    n = len(m)
    rows = [[Fraction(v) for v in row] + [Fraction(int(i == j)) for j in range(n)]
            for i, row in enumerate(m)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if rows[r][col] != 0), None)
        if pivot is None:
            raise ValueError("the mixer matrix is singular")
        rows[col], rows[pivot] = rows[pivot], rows[col]
        p = rows[col][col]
        rows[col] = [v / p for v in rows[col]]
        for r in range(n):
            f = rows[r][col]
            if r != col and f != 0:
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[col])]
    return tuple(tuple(float(v) for v in row[n:]) for row in rows)


def allocate4(mi, fmax: float, thrust: float, tx: float, ty: float, tz: float) -> list:
    """Rotor thrusts from (T, tau) through the inverse mixer ``mi``; yaw yields first to
    saturation."""
    base = [mi[i][0] * thrust + mi[i][1] * tx + mi[i][2] * ty for i in range(4)]
    yaw = [mi[i][3] * tz for i in range(4)]
    k = 1.0
    for b, w in zip(base, yaw):
        if b + w > fmax and w > 0.0:
            k = min(k, max(0.0, (fmax - b) / w))
        elif b + w < 0.0 and w < 0.0:
            k = min(k, max(0.0, -b / w))
    return [min(max(b + k * w, 0.0), fmax) for b, w in zip(base, yaw)]


def allocate4_lowering(mi, fmax: float, thrust: float, tx: float, ty: float, tz: float) -> list:
    """:func:`allocate4` with the torques given by lowering rotors only: the collective moves
    down until no rotor is above its share (``mi[i][0]``) of the thrust asked, so that no rotor
    is asked to push harder for a torque. While a rotor is lost but not yet known, the one that
    would have to push may be it; lowering, the rotor opposite it goes down twice as far
    instead, and the torque is given. The collective's loss is the price."""
    f = allocate4(mi, fmax, thrust, tx, ty, tz)
    over, k = max((fi - row[0] * thrust, i) for i, (fi, row) in enumerate(zip(f, mi)))
    if over <= 0.0:
        return f
    return allocate4(mi, fmax, max(thrust - over / mi[k][0], 0.0), tx, ty, tz)


def allocate3(keep, mi, fmax: float, thrust: float, tx: float, ty: float) -> list:
    """Three remaining rotors ``keep`` (with the 3x3 inverse ``mi``) for (T, tau_phi,
    tau_theta), attitude before thrust.

    The rotor opposite the lost one carries no collective thrust (its row has no T term): it
    alone sets the torque about the lost rotor's diagonal, and can only push. A request it
    cannot meet loses just that torque component (the other diagonal is kept whole). Then,
    when the two side rotors leave [0, f_max], the collective thrust moves first, to the
    nearest value that keeps the torques; if no thrust can, the torques shrink.
    """
    # the opposite rotor: b = c1 tx + c2 ty must lie in [0, fmax]
    for row in mi:
        if abs(row[0]) < 1e-12:
            c1, c2 = row[1], row[2]
            b = c1 * tx + c2 * ty
            target = min(max(b, 0.0), fmax)
            if target != b:
                k = (target - b) / (c1 * c1 + c2 * c2)
                tx, ty = tx + k * c1, ty + k * c2
    k = 1.0
    t_ok = thrust
    for _ in range(12):
        lo, hi = -math.inf, math.inf
        for row in mi:
            ai = row[0]
            if abs(ai) < 1e-12:
                continue
            bi = k * (row[1] * tx + row[2] * ty)
            lo = max(lo, -bi / ai)
            hi = min(hi, (fmax - bi) / ai)
        if lo <= hi:
            t_ok = min(max(thrust, lo), hi)
            break
        k *= 0.7
    f = [0.0, 0.0, 0.0, 0.0]
    for row, i in zip(mi, keep):
        f[i] = min(max(row[0] * t_ok + k * (row[1] * tx + row[2] * ty), 0.0), fmax)
    return f


def pair_axes(lw: float, ll: float):
    """For each rotor that may be lost: ``(p1, p2, o, b_x, b_y, arm, arm_o)``: the two rotors of
    the other diagonal and the one opposite the lost one (indices 0..3), the unit vector b in the
    body x-y plane about which the pair's differential thrust f_p1 - f_p2 turns the body, the
    torque per newton of it, N m/N, and the torque per newton of the opposite rotor's thrust
    about a = (b_y, -b_x) (the axis that makes (a, b, z) right-handed), N m/N.

    A rotor at (x, y) pushing f up (-z) gives the torque (-y f, x f, 0), eq. (4); the two rotors
    of a diagonal sit at opposite points, so their torques are f_p1 t and -f_p2 t with
    t = (ROLL_SIGN l_w, PITCH_SIGN l_l) of p1."""
    from .rigidbody import PITCH_SIGN, ROLL_SIGN

    out = []
    for lost in range(4):
        o = (lost + 2) % 4
        p1, p2 = sorted({0, 1, 2, 3} - {lost, o})
        tx, ty = ROLL_SIGN[p1] * lw, PITCH_SIGN[p1] * ll
        arm = math.hypot(tx, ty)
        bx, by = tx / arm, ty / arm
        arm_o = by * ROLL_SIGN[o] * lw - bx * PITCH_SIGN[o] * ll
        out.append((p1, p2, o, bx, by, arm, arm_o))
    return tuple(out)


def allocate_a(fmax: float, need: float, eff: float):
    """``(f_o, f_l)``: the thrusts the rotor opposite the isolated one and the isolated rotor,
    flown on what is left of it (``eff`` = 1 - alpha_hat > 0; its command is f_l / eff), give
    for the torque about a worth ``need`` newtons of the opposite rotor's thrust: each can only
    push, the opposite one for need > 0, the isolated one for need < 0, each up to its most."""
    fo = min(need, fmax) if need > 0.0 else 0.0
    fl = min(-need, eff * fmax) if need < 0.0 else 0.0
    return fo, fl


def allocate2(fmax: float, thrust: float, diff: float):
    """``(f_p1, f_p2)`` for the collective ``thrust`` and the differential ``diff`` = f_p1 -
    f_p2, N: the differential first (clipped to [-f_max, f_max]), then the collective moved to
    the nearest value that keeps both thrusts in [0, f_max]."""
    d = -fmax if diff < -fmax else (fmax if diff > fmax else diff)
    ad = abs(d)
    t = ad if thrust < ad else (2.0 * fmax - ad if thrust > 2.0 * fmax - ad else thrust)
    return 0.5 * (t + d), 0.5 * (t - d)
