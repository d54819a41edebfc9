"""Controller (eqs. 11-22): hover, allocation against the plant's mixer, saturation, fault mode."""
import dataclasses
import random

import pytest

from quadfdi.components.airframe import HUMMINGBIRD
from quadfdi.components.allocation import allocate3, allocate4, allocate4_lowering, inverse_mixers
from quadfdi.components.controller import DEFAULT_CONTROLLER, Controller, ControllerParams
from quadfdi.components.errors import ParameterError
from quadfdi.components.params import with_values
from quadfdi.components.rigidbody import mixer

IDX = Controller.input_index()
M = mixer(HUMMINGBIRD.l_w, HUMMINGBIRD.l_l, HUMMINGBIRD.mu)
MINV, MINV3 = inverse_mixers(HUMMINGBIRD.l_w, HUMMINGBIRD.l_l, HUMMINGBIRD.mu)
FMAX = HUMMINGBIRD.f_max


def alloc4(*want):
    return allocate4(MINV, FMAX, *want)


def alloc3(lost0, *want):
    keep, mi = MINV3[lost0]
    return allocate3(keep, mi, FMAX, *want)


def mix(f):
    return [sum(M[r][i] * f[i] for i in range(4)) for r in range(4)]


def hover_controller():
    c = Controller()
    c.u[IDX["pos[3]"]] = -2.0
    c.u[IDX["pos_ref[3]"]] = -2.0
    return c


def test_hover_commands_hover_thrust():
    c = hover_controller()
    c.step(0.0, 1e-3)
    assert c.y[0:4] == pytest.approx([HUMMINGBIRD.hover_thrust] * 4, abs=1e-12)
    assert c.get("mode") == 0


def test_four_rotor_allocation_inverts_the_plant_mixer():
    rng = random.Random(1)
    for _ in range(200):
        want = (rng.uniform(5, 12), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1),
                rng.uniform(-0.01, 0.01))
        f = alloc4(*want)
        assert mix(f) == pytest.approx(list(want), abs=1e-12)


def test_saturation_gives_up_yaw_first_and_stays_in_limits():
    f = alloc4(7.0, 0.0, 0.0, 0.5)  # far more yaw than four rotors can give
    assert all(0.0 <= v <= HUMMINGBIRD.f_max for v in f)
    got = mix(f)
    assert got[0] == pytest.approx(7.0, abs=1e-12)  # thrust kept
    assert got[1] == pytest.approx(0.0, abs=1e-12) and got[2] == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < got[3] < 0.5
    f = alloc4(40.0, 0.0, 0.0, 0.0)
    assert f == [HUMMINGBIRD.f_max] * 4


@pytest.mark.parametrize("lost", [1, 2, 3, 4])
def test_three_rotor_allocation(lost):
    opposite = (lost + 1) % 4  # 0-based index of the rotor diagonally opposite the lost one
    # a torque the opposite rotor can give (it pushes), with a small one about the other diagonal
    want = (7.0, 0.3 * M[1][opposite] + 0.01, 0.3 * M[2][opposite] - 0.01)
    f = alloc3(lost - 1, *want)
    assert f[lost - 1] == 0.0
    assert all(0.0 < v < FMAX for i, v in enumerate(f) if i != lost - 1), f
    assert mix(f)[:3] == pytest.approx(list(want), abs=1e-12)
    # a torque the opposite rotor would have to pull for is dropped, not turned into thrust loss
    f = alloc3(lost - 1, 7.0, -0.3 * M[1][opposite], -0.3 * M[2][opposite])
    assert all(0.0 <= v <= HUMMINGBIRD.f_max for v in f)
    assert mix(f)[0] == pytest.approx(7.0, abs=1e-9)


def test_position_error_tilts_the_right_way():
    c = hover_controller()
    c.u[IDX["pos_ref[1]"]] = 1.0   # target ahead (north): nose down
    c.u[IDX["pos_ref[2]"]] = 1.0   # and to the right (east): roll right
    c.step(0.0, 1e-3)
    assert c.get("eta_des[2]") < -0.01
    assert c.get("eta_des[1]") > 0.01


def test_yaw_transformation_turns_the_targets():
    """Eq. (19): with the body turned by 90 deg, a target ahead (north) needs roll, not pitch."""
    c = hover_controller()
    c.u[IDX["eta[3]"]] = 1.5707963267948966
    c.u[IDX["yaw_ref"]] = 1.5707963267948966
    c.u[IDX["pos_ref[1]"]] = 1.0
    c.step(0.0, 1e-3)
    assert abs(c.get("eta_des[2]")) < 1e-9
    assert c.get("eta_des[1]") < -0.01  # north is to the left: roll left


def test_fault_mode_has_its_own_horizontal_gains():
    """The outer loop flies on lambda_xy_fault, ki_xy_fault, rho_xy_fault once a rotor is
    isolated and on the normal gains otherwise: the same position error asks for a different
    tilt only in fault mode, and the fault gains do not touch the normal mode; at a high yaw
    rate they give way to the normal ones."""
    def tilt(fault, spin=0.0, **gains):
        c = Controller(with_values(ControllerParams(), gains))
        c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
        c.u[IDX["eta_dot[3]"]] = spin
        c.u[IDX["pos_ref[1]"]] = 0.1
        c.u[IDX["fault"]], c.u[IDX["rotor"]] = (1, 2) if fault else (0, 0)
        c.step(0.0, 1e-3)
        assert c.get("mode") == (2 if fault else 0)
        return c.get("eta_des[2]")

    soft = {"lambda_xy_fault": 1.0, "rho_xy_fault": 2.0, "ki_xy_fault": 1.0}
    assert tilt(False) == tilt(False, **soft)
    assert tilt(True) < tilt(True, **soft) < 0.0  # a target ahead: nose down, less when soft
    # they fade out with the spin: all of them up to fault_gain_spin (15 rad/s), none from 25
    assert tilt(True, 14.0) == tilt(True, 14.0, rho_xy=2.0)
    assert tilt(True, 14.0) < tilt(True, 14.0, **soft)
    assert tilt(True, -26.0) == tilt(True, -26.0, **soft)
    assert tilt(True, -26.0) != tilt(True, -26.0, rho_xy=2.0)
    assert tilt(True, 14.0) < tilt(True, 20.0) < tilt(True, 26.0)


@pytest.mark.parametrize("law", [0, 1, 2])
def test_fault_mode_gives_up_the_isolated_rotor(law):
    c = Controller(with_values(ControllerParams(), {"fault_law": law}))
    c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
    c.u[IDX["fault"]] = 1
    c.u[IDX["rotor"]] = 3
    # (law 2 answers the opposite rotor's torque as its motor model winds it down first)
    for k in range(1 if law < 2 else 500):
        c.step(k * 1e-3, 1e-3)
    assert c.get("mode") == 3
    assert c.get("thrust_cmd[3]") == 0.0
    assert sum(c.y[0:4]) == pytest.approx(HUMMINGBIRD.mass * HUMMINGBIRD.g, rel=1e-9)
    # a decision without an isolated rotor keeps the normal mode (law 2: once the rotor's
    # low-passed estimate says it is healthy)
    c.u[IDX["alpha_hat[3]"]] = 0.0
    c.u[IDX["rotor"]] = 0
    for k in range(1 if law < 2 else 500):
        c.step(1.0 + k * 1e-3, 1e-3)
    assert c.get("mode") == 0


def test_two_rotor_flight_flies_the_other_diagonal():
    """fault_law 2: the lost rotor (once given up for good) and the one opposite it commanded
    to zero; the other
    diagonal carries the weight, vertical first; with the axis on target its differential only
    answers the torques the motor model still has (the opposite rotor winding down), so the two
    thrusts meet once those have died away."""
    from quadfdi.components.allocation import allocate2, pair_axes

    for rotor in (1, 2, 3, 4):
        c = Controller()
        c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
        c.u[IDX["fault"]], c.u[IDX["rotor"]] = 1, rotor
        opposite = (rotor + 1) % 4 + 1
        for k in range(1000):
            # the lost rotor probed until its estimate has given it up for good (alpha_hat
            # unconnected: 1, so once its 0.1 s low-pass has passed give_up, after 0.23 s)
            probe = c.params.probe_thrust if c.given_up != rotor else 0.0
            c.step(k * 1e-3, 1e-3)
            assert c.get("mode") == rotor
            assert c.get(f"thrust_cmd[{rotor}]") == probe
            assert c.get(f"thrust_cmd[{opposite}]") == 0.0
            pair = [c.get(f"thrust_cmd[{i}]") for i in (1, 2, 3, 4) if i not in (rotor, opposite)]
            assert sum(pair) <= HUMMINGBIRD.mass * HUMMINGBIRD.g * (1.0 + 1e-9)
        assert sum(pair) == pytest.approx(HUMMINGBIRD.mass * HUMMINGBIRD.g, rel=1e-9)
        assert pair[0] == pytest.approx(pair[1], abs=1e-6)
    # the pair's torque axis is perpendicular to its diagonal; the differential comes first
    axes = pair_axes(0.12, 0.12)
    assert [a[:3] for a in axes] == [(1, 3, 2), (0, 2, 3), (1, 3, 0), (0, 2, 1)]
    assert allocate2(6.0, 11.5, 2.0) == (6.0, 4.0)
    assert allocate2(6.0, 1.0, -3.0) == (0.0, 3.0)
    assert allocate2(6.0, 5.0, 9.0) == (6.0, 0.0)


def test_a_rotor_with_effectiveness_left_keeps_flying():
    """fault_law 2 with the detector's estimate: below give_up the isolated rotor is flown on
    what is left of it (mode 4 + rotor), at or above it given up; once the low-passed estimate
    is there, for good; a decision that clears keeps the rotor isolated while the estimate is at
    or above recover."""
    c = Controller()
    c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
    c.u[IDX["fault"]], c.u[IDX["rotor"]] = 1, 2
    c.u[IDX["alpha_hat[2]"]] = 0.8
    for k in range(200):
        c.step(k * 1e-3, 1e-3)
    assert c.get("mode") == 6 and c.given_up == 0
    c.u[IDX["alpha_hat[2]"]] = 0.99  # gone: two-rotor flight, the rotor probed until given up
    c.step(0.2, 1e-3)
    assert c.get("mode") == 2 and c.given_up == 0
    assert c.get("thrust_cmd[2]") == c.params.probe_thrust > 0.0
    for k in range(300):
        c.step(0.201 + k * 1e-3, 1e-3)
    assert c.given_up == 2 and c.get("thrust_cmd[2]") == 0.0
    c.u[IDX["alpha_hat[2]"]] = 0.5  # an estimate that falls no longer brings it back
    c.step(0.6, 1e-3)
    assert c.get("mode") == 2
    c.u[IDX["fault"]] = 0  # the decision cleared, the estimate still says damaged: held
    for k in range(100):
        c.step(0.601 + k * 1e-3, 1e-3)
        assert c.get("mode") == 2
    c.u[IDX["alpha_hat[2]"]] = 0.2  # once its low-passed value is below recover: normal mode
    for k in range(300):
        c.step(0.701 + k * 1e-3, 1e-3)
    assert c.get("mode") == 0 and c.given_up == 0 and c.held == 0


def test_probe_thrust():
    """probe_thrust 0 commands a rotor that is not flown to zero at once; more than f_max is
    refused with the parameter, its value and what is allowed."""
    c = Controller(dataclasses.replace(DEFAULT_CONTROLLER, probe_thrust=0.0))
    c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
    c.u[IDX["fault"]], c.u[IDX["rotor"]] = 1, 4
    c.u[IDX["alpha_hat[4]"]] = 0.99
    c.step(0.0, 1e-3)
    assert c.get("mode") == 4 and c.given_up == 0 and c.get("thrust_cmd[4]") == 0.0
    with pytest.raises(ParameterError, match="probe_thrust.*at most f_max"):
        Controller(dataclasses.replace(DEFAULT_CONTROLLER, probe_thrust=7.0))


def test_an_alarm_without_an_isolated_rotor_releases_yaw():
    """While the detector's decision is up and no rotor is isolated, the normal mode commands no
    yaw torque (alarm_yaw_release 1, the default): with a yaw error to answer the commands'
    tau_psi (eq. 4) is zero, roll, pitch and thrust are answered as without the alarm; with
    alarm_yaw_release 0, or without the alarm, the yaw error is answered (alarm_lowering off:
    the next test)."""
    p = HUMMINGBIRD

    def yaw_torque(fault, release):
        c = Controller(dataclasses.replace(DEFAULT_CONTROLLER, alarm_yaw_release=release,
                                           alarm_lowering=0.0))
        c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
        c.u[IDX["yaw_ref"]], c.u[IDX["eta[1]"]] = 0.3, 0.05
        c.u[IDX["fault"]] = fault
        c.step(0.0, 1e-3)
        assert c.get("mode") == 0
        f = [c.get(f"thrust_cmd[{i}]") for i in (1, 2, 3, 4)]
        return [sum(m * v for m, v in zip(row, f)) for row in mixer(p.l_w, p.l_l, p.mu)]

    released, flown = yaw_torque(1, 1), yaw_torque(0, 1)
    assert released[3] == pytest.approx(0.0, abs=1e-12) and flown[3] > 1e-3
    assert released[:3] == pytest.approx(flown[:3], rel=1e-9, abs=1e-12)
    assert yaw_torque(1, 0) == pytest.approx(flown, rel=1e-12, abs=1e-15)


def test_lowering_allocation_gives_the_torques_with_no_rotor_above_its_share():
    want = (7.0, 0.12, -0.05, 0.0)
    f, plain = allocate4_lowering(MINV, FMAX, *want), alloc4(*want)
    got = mix(f)
    assert got[1:] == pytest.approx(want[1:], abs=1e-12)  # the torques as asked
    assert max(f) == pytest.approx(want[0] / 4.0, abs=1e-12)  # at its share of the thrust asked
    assert got[0] == pytest.approx(want[0] - 4.0 * (max(plain) - want[0] / 4.0), abs=1e-12)
    assert all(a <= b + 1e-12 for a, b in zip(f, plain))  # no rotor pushes harder
    assert allocate4_lowering(MINV, FMAX, 7.0, 0.0, 0.0, 0.0) == alloc4(7.0, 0.0, 0.0, 0.0)


def test_an_alarm_gives_the_torques_by_lowering_rotors_for_alarm_lowering_seconds():
    """In the first alarm_lowering (30 ms) of a decision with no rotor isolated the normal mode's
    roll and pitch torques come from lowering rotors only (a lost rotor cannot push, so the one
    opposite goes down twice as far); after that, and without the alarm, the allocation is
    allocate4's."""
    def commands(fault, steps):
        c = Controller()
        c.u[IDX["pos[3]"]] = c.u[IDX["pos_ref[3]"]] = -2.0
        c.u[IDX["eta[1]"]] = 0.05
        c.u[IDX["fault"]] = fault
        for k in range(steps):
            c.step(k * 1e-3, 1e-3)
        return [c.get(f"thrust_cmd[{i}]") for i in (1, 2, 3, 4)], c

    for steps in (1, 30):
        (low, c), (flown, _) = commands(1, steps), commands(0, steps)
        t_low, t_flown = mix(low), mix(flown)
        assert t_low[1:3] == pytest.approx(t_flown[1:3], rel=1e-9)  # roll and pitch as asked
        assert max(low) <= t_flown[0] / 4.0 + 1e-9 < max(flown)  # none pushes above its share
        assert t_low[0] < t_flown[0] - 0.1  # the collective pays for it
        assert c.alarm_time == pytest.approx(steps * 1e-3)
    (late, c), (flown, _) = commands(1, 31), commands(0, 31)
    assert late == pytest.approx(flown, rel=1e-9)  # 30 ms on: allocate4, pushing again
    assert c.get_state()["alarm_time"] == pytest.approx(0.031)


def test_two_rotor_collective():
    """fault_law 2's collective: the least-squares thrust along the body axis with the vertical
    error weighted fault_vertical_weight times: the desired force's size when the axis is on it;
    at a tilt away from it, between its projection and its vertical part over z_z, nearer the
    vertical one the larger the weight; weight 0 keeps the vertical force first."""
    import math

    from quadfdi.components.fault_laws import two_rotor_collective

    f = (0.5, 0.0, -7.0)
    n = math.sqrt(sum(v * v for v in f))
    axis = tuple(-v / n for v in f)
    for w in (0.0, 1.0, 3.0, 10.0):
        p = dataclasses.replace(DEFAULT_CONTROLLER, fault_vertical_weight=w)
        proj = -sum(a * b for a, b in zip(f, axis))
        assert two_rotor_collective(p, *f, *axis, proj) == pytest.approx(n, rel=1e-12)
    tilt = 0.8  # the body tilted 0.8 rad about x, the desired force nearly vertical
    z = (0.0, -math.sin(tilt), math.cos(tilt))
    proj = -sum(a * b for a, b in zip(f, z))
    vertical = 7.0 / z[2]
    got = [two_rotor_collective(dataclasses.replace(DEFAULT_CONTROLLER, fault_vertical_weight=w),
                                *f, *z, proj) for w in (1.0, 3.0, 10.0, 1e6)]
    assert got[0] == pytest.approx(proj, rel=1e-12)  # weight 1: the projection
    assert proj < got[1] < got[2] < got[3] < vertical
    assert got[3] == pytest.approx(vertical, rel=1e-5)
    old = dataclasses.replace(DEFAULT_CONTROLLER, fault_vertical_weight=0.0)
    assert two_rotor_collective(old, *f, *z, proj) == vertical
    assert DEFAULT_CONTROLLER.fault_vertical_weight == 3.0


def test_reference_acceleration_is_low_passed():
    """acc_ref_tau: a step of the reference acceleration reaches the outer loop with the
    first-order lag (1 - exp(-t / tau)), so a waypoint switch does not step the attitude."""
    import math

    c = hover_controller()
    c.u[IDX["acc_ref[1]"]] = 1.0
    tau = c.params.acc_ref_tau
    assert tau > 0.0
    c.step(0.0, 1e-3)  # the first step takes the reference as it is
    c.u[IDX["acc_ref[1]"]] = 2.0
    for k in range(100):
        c.step((k + 1) * 1e-3, 1e-3)
    assert c.acc[0] == pytest.approx(2.0 - math.exp(-0.1 / tau), rel=1e-9)


def test_state_round_trip():
    a, b = hover_controller(), Controller()
    a.u[IDX["pos_ref[1]"]] = 0.5
    for k in range(50):
        a.step(k * 1e-3, 1e-3)
    b.set_state(a.get_state())
    a.step(0.05, 1e-3)
    b.step(0.05, 1e-3)
    assert a.y == b.y
