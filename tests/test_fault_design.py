"""The fault-mode gains' design (orchestrator/design.py): the spin-up the finite-horizon LQR is
planned along, and its gains against the frozen-rate LQR's."""
import math

import numpy as np
import pytest

from quadfdi.components.controller import DEFAULT_CONTROLLER as P
from quadfdi.orchestrator.design import (FAULT_RATE_GRID, SPIN_UP_END, fault_gains, spin_up,
                                         spin_up_gains)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_spin_up_turns_against_the_lost_rotors_reaction(sign):
    r_of_t, t_of_r, r_end = spin_up(P, sign)
    acc = P.mu * P.mass * P.g / P.J_z
    assert r_of_t(0.0) == 0.0
    assert r_of_t(1e-4) / 1e-4 == pytest.approx(-sign * acc, rel=1e-4)  # J_z r_dot = mu m g
    r_s = P.mu * P.mass * P.g / P.drag_r
    assert r_end == pytest.approx(-sign * SPIN_UP_END * r_s)
    assert r_of_t(100.0) == pytest.approx(-sign * r_s, rel=1e-6)  # drag_r r balances it
    for t in (0.05, 0.2, 1.0, 3.0):
        assert t_of_r(r_of_t(t)) == pytest.approx(t, rel=1e-9)


def test_spin_up_without_drag_grows_at_a_constant_rate():
    import dataclasses

    p = dataclasses.replace(P, drag_r=0.0)
    r_of_t, t_of_r, r_end = spin_up(p, 1.0)
    acc = p.mu * p.mass * p.g / p.J_z
    assert r_of_t(0.5) == pytest.approx(-0.5 * acc)
    assert t_of_r(r_of_t(0.5)) == pytest.approx(0.5)
    assert r_end == -30.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_spin_up_rows_are_where_the_body_spins_up_and_meet_the_frozen_ones(sign):
    frozen, planned = fault_gains()[sign], fault_gains(spin_up=True)[sign]
    _, _, r_end = spin_up(P, sign)
    changed = [a[0] for a, b in zip(frozen, planned) if a != b]
    inside = [r for r in FAULT_RATE_GRID if 0.0 <= -sign * r < abs(r_end)]
    assert changed == inside  # only the rows of the spin-up, each of them
    # near its end the finite horizon is long: the gains are those of the rate held
    last = max(inside, key=abs)
    a = np.array(dict((row[0], row[1:]) for row in frozen)[last])
    b = np.array(dict((row[0], row[1:]) for row in planned)[last])
    assert np.allclose(a, b, rtol=0.02, atol=1e-3)


def test_spin_up_gains_look_ahead_of_the_rate_held():
    """For the sign-(-1) rotors the coupling c = (J_z - J_t) r + h is -0.0098 N m s at rest and
    passes through zero at r = 1.8 rad/s on the way to the steady spin. The frozen-rate gains
    treat each rate as if it lasted; the planned ones differ over the whole first half of the
    spin-up, most at its start, where they answer the opposite rotor's decaying torque T_a
    harder (the coupling that turns omega_a is about to vanish, then to grow the other way)."""
    frozen = dict((row[0], np.array(row[1:])) for row in fault_gains()[-1.0])
    planned = dict((row[0], np.array(row[1:])) for row in fault_gains(spin_up=True)[-1.0])
    rates = [r for r in frozen if 0.0 <= r < 15.0]
    gap = {r: float(np.abs(planned[r] - frozen[r]).max()) for r in rates}
    assert min(gap.values()) > 0.5
    assert max(gap, key=gap.get) == 0.0
    assert abs(planned[0.0][5]) > 1.5 * abs(frozen[0.0][5])  # k_6, the gain on T_a


def test_spin_up_gains_are_deterministic():
    import control  # noqa: F401  (the design's dependency)

    jt = 0.5 * (P.J_x + P.J_y)
    h = 2.0 * P.I_rotor * math.sqrt(P.mass * P.g / (2.0 * P.k_f))
    q = np.diag([20.0, 20.0, 0.002, 0.002, 0.0, 0.0])
    rw = np.diag([1e4, 0.5])
    args = (P, -1.0, [0.0, 1.870356, 9.827833], q, rw, h, jt, 0.01875, 0.025)
    a, b = spin_up_gains(*args), spin_up_gains(*args)
    assert a.keys() == b.keys() == {0.0, 1.870356, 9.827833}
    assert all(np.array_equal(a[r], b[r]) for r in a)
