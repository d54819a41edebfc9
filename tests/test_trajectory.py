"""The waypoint reference of §5.2: exact second-order filtering, convergence to every waypoint,
outputs that are each other's derivatives, and target switches at the right instant."""
from __future__ import annotations

import json
import math

import pytest

from quadfdi.components.params import ParameterError, with_values
from quadfdi.components.trajectory import (SQUARE, Trajectory, TrajectoryParams, final_waypoint,
                                           waypoints)

POS, VEL, ACC, YAW, WP = slice(0, 3), slice(3, 6), slice(6, 9), 9, 10


def _fly(tr: Trajectory, t_end: float, dt: float, t0: float = 0.0) -> list[list[float]]:
    """Outputs at t0 + dt, t0 + 2 dt, ... t_end."""
    out = []
    for k in range(round((t_end - t0) / dt)):
        tr.step(t0 + k * dt, dt)
        out.append(list(tr.y))
    return out


def test_default_course_is_the_square_at_2_m():
    assert waypoints(SQUARE) == [(0.0, 0.0, 0.0, -2.0), (1.0, 2.0, 0.0, -2.0),
                                 (5.0, 2.0, 2.0, -2.0), (9.0, 0.0, 2.0, -2.0),
                                 (13.0, 0.0, 0.0, -2.0)]
    assert final_waypoint(SQUARE) == (0.0, 0.0, -2.0) == Trajectory().final_waypoint
    assert SQUARE.waypoint_x[5:] == (0.0,) * 3 and SQUARE.waypoint_time[5:] == (13.0,) * 3


def test_starts_at_rest_at_waypoint_1():
    tr = Trajectory()
    assert tr.y[POS] == [0.0, 0.0, -2.0]
    assert tr.y[VEL] == [0.0] * 3 and tr.y[ACC] == [0.0] * 3
    assert tr.y[WP] == 1 and tr.y[YAW] == 0.0


def test_converges_to_every_waypoint():
    p = with_values(SQUARE, {f"waypoint_time[{i}]": 15.0 * (i - 1) for i in range(2, 6)})
    tr = Trajectory(p)
    dt = 0.01
    t = 0.0
    for i, (t_i, x, y, z) in enumerate(waypoints(p)):
        t_next = t_i + 15.0
        _fly(tr, t_next, dt, t)
        t = t_next
        assert math.dist(tr.y[POS], (x, y, z)) < 1e-4, f"waypoint {i + 1}"
        assert max(map(abs, tr.y[VEL])) < 1e-4


@pytest.mark.parametrize("zeta", [1.0, 0.5, 2.0])
def test_step_response_is_exact(zeta):
    # from rest 2 m short of the target: e(t) of a second-order system (critically, under-,
    # over-damped), compared with the closed form
    wn = 1.2
    p = TrajectoryParams(zeta=zeta, omega_n=wn)
    tr = Trajectory(p)
    rows = _fly(tr, 4.0, 0.001, 1.0)  # wp2 (2, 0, -2) is the target from t = 1
    for k in (1, 500, 1500, 2999):
        s = (k + 1) * 0.001
        if zeta == 1.0:
            e = (1 + wn * s) * math.exp(-wn * s)
        elif zeta < 1.0:
            wd = wn * math.sqrt(1 - zeta ** 2)
            e = math.exp(-zeta * wn * s) * (math.cos(wd * s) + zeta * wn / wd * math.sin(wd * s))
        else:
            r1 = -wn * (zeta - math.sqrt(zeta ** 2 - 1))
            r2 = -wn * (zeta + math.sqrt(zeta ** 2 - 1))
            e = (r2 * math.exp(r1 * s) - r1 * math.exp(r2 * s)) / (r2 - r1)
        assert rows[k][0] == pytest.approx(2.0 - 2.0 * e, abs=1e-12)


def test_vel_and_acc_are_the_derivatives_of_pos():
    dt = 0.001
    rows = _fly(Trajectory(), 14.0, dt)
    for k in range(1, len(rows) - 1, 97):
        if any(abs((k + 1) * dt - ts) < 2 * dt for ts in (1.0, 5.0, 9.0, 13.0)):
            continue  # acc jumps at a switch
        for i in range(3):
            dpos = (rows[k + 1][i] - rows[k - 1][i]) / (2 * dt)
            dvel = (rows[k + 1][3 + i] - rows[k - 1][3 + i]) / (2 * dt)
            assert dpos == pytest.approx(rows[k][3 + i], abs=1e-5)
            assert dvel == pytest.approx(rows[k][6 + i], abs=1e-5)


def test_target_switches_at_its_time_and_acc_uses_it():
    tr = Trajectory()
    rows = _fly(tr, 1.0, 0.001)
    assert rows[-2][WP] == 1 and rows[-1][WP] == 2  # output at t = 1.0 has the new target
    assert rows[-1][ACC] == pytest.approx([1.2 ** 2 * 2.0, 0.0, 0.0])  # still at wp1, at rest
    assert rows[-1][POS] == [0.0, 0.0, -2.0]


def test_switch_inside_a_step_is_split_exactly():
    p = with_values(SQUARE, {"waypoint_time[2]": 1.0005})
    coarse = Trajectory(p)
    _fly(coarse, 3.0, 0.001)
    fine = Trajectory(p)
    _fly(fine, 3.0, 0.0005)
    assert coarse.y[:9] == pytest.approx(fine.y[:9], abs=1e-12)


def test_single_waypoint_holds_position():
    tr = Trajectory(with_values(SQUARE, {"n_waypoints": 1}))
    _fly(tr, 20.0, 0.01)
    assert tr.y[POS] == [0.0, 0.0, -2.0] and tr.y[WP] == 1
    assert tr.final_waypoint == (0.0, 0.0, -2.0)


def test_decreasing_waypoint_times_are_refused():
    with pytest.raises(ParameterError, match=r"waypoint_time\[3\]"):
        Trajectory(with_values(SQUARE, {"waypoint_time[3]": 0.5}))
    Trajectory(with_values(SQUARE, {"waypoint_time[7]": 0.5, "n_waypoints": 5}))  # unused slot


def test_state_round_trips_through_json():
    a = Trajectory()
    _fly(a, 2.0, 0.001)
    b = Trajectory()
    b.set_state(json.loads(json.dumps(a.get_state())))
    assert b.y == a.y
    _fly(a, 3.0, 0.001, 2.0)
    _fly(b, 3.0, 0.001, 2.0)
    assert b.y == a.y


def test_the_target_carried_from_the_last_step_is_the_one_found_afresh():
    """step takes the target at t from the step that ended at t; the same outputs, bit for
    bit, as finding it afresh every step: on the master's clock, over steps that straddle
    switches and switches closer than a step, and after jumps in time back and forth across
    switches (a restored state, another master)."""
    p = with_values(SQUARE, {"waypoint_time[3]": 5.0004, "waypoint_time[4]": 5.0009})
    carried, fresh = Trajectory(p), Trajectory(p)
    steps = [(k * 1_000_000, 1_000_000) for k in range(5003)]           # to 5.003 s
    steps += [(4_999_500_000 + k * 700_000, 700_000) for k in range(10)]  # back before 5 s
    steps += [(8_999_500_000 + k * 3_300_000, 3_300_000) for k in range(5)]  # on across 9 s
    steps += [(1_000_000, 1_000_000), (2_000_000, 1_000_000)]             # back to the start
    for t_ns, h_ns in steps:
        t, t_next = t_ns / 1e9, (t_ns + h_ns) / 1e9
        fresh._target_time = None
        carried.step(t, t_next - t)
        fresh.step(t, t_next - t)
        assert [v.hex() if isinstance(v, float) else v for v in carried.y] == \
            [v.hex() if isinstance(v, float) else v for v in fresh.y], t
