"""Fault detector (eqs. 33-42, Tables 1-3) and the design of its gain L (python-control)."""
import numpy as np
import pytest

from quadfdi.components import detector_gains
from quadfdi.components.controller import Controller
from quadfdi.components.detector import (DEFAULT_DETECTOR, PROFILES, FaultDetector, decide,
                                         measured_terms, model_derivative, rates)
from quadfdi.components.params import with_values
from quadfdi.components.plant import Plant
from quadfdi.components.rigidbody import (PITCH_SIGN, ROLL_SIGN, YAW_SIGN, body_constants,
                                          body_rates, body_z_axis, gyro, h_times, hdot_omega)
from quadfdi.orchestrator.design import POLES, design_gains, noise_gains, pole_list

OUT = FaultDetector.output_index()
DT = 1e-3


def hover_loop(seconds, alpha=None, wind_moment=None, ref_x=0.0, gust_start=0.2):
    """Plant, controller and detector in a Jacobi loop at 1 ms around a hover at 2 m."""
    # the plant's state straight into the detector: no sensor, no measurement delay, no noise
    plant, ctl = Plant(), Controller()
    det = FaultDetector(with_values(PROFILES["ideal"], {"measurement_delay": 0}))
    ci = Controller.input_index()
    det.u[0:12] = plant.y[0:12]
    det.u[12:16] = ctl.y[0:4]
    det.reset()
    plant.u[0:4] = ctl.y[0:4]
    ctl.u[ci["pos_ref[1]"]] = ref_x
    ctl.u[ci["pos_ref[3]"]] = -2.0
    history = []
    for k in range(int(round(seconds / DT))):
        ctl.u[0:12] = plant.y[0:12]
        ctl.u[ci["fault"]], ctl.u[ci["rotor"]] = det.y[OUT["fault"]], det.y[OUT["rotor"]]
        det.u[0:12] = plant.y[0:12]
        det.u[12:16] = ctl.y[0:4]
        if alpha:
            plant.u[4:8] = alpha
        t = k * DT
        if wind_moment and t >= gust_start - 1e-12:
            plant.u[11:14] = wind_moment
        ctl.step(t, DT)
        det.step(t, DT)
        plant.step(t, DT)
        plant.u[0:4] = ctl.y[0:4]
        history.append(list(det.y))
    return history


@pytest.mark.parametrize("profile", sorted(POLES))
def test_gain_places_the_requested_poles(profile):
    lgain, xi, a_lin = design_gains(None, POLES[profile])
    eig = np.sort(np.linalg.eigvals(a_lin - lgain @ np.eye(12)).real)
    assert eig == pytest.approx(np.sort(pole_list(POLES[profile])), abs=1e-6)
    a_o = a_lin - lgain
    assert np.abs(a_o.T @ xi + xi @ a_o + np.eye(12)).max() < 1e-8
    assert np.all(np.linalg.eigvalsh(0.5 * (xi + xi.T)) > 0)
    assert not lgain[:, 6:].any()  # the rate columns are zero (see orchestrator/design.py)


@pytest.mark.parametrize("profile", sorted(POLES))
def test_stored_gains_are_the_designed_ones(profile):
    """components/detector_gains.py is what `quadfdi design` computes now (not stale)."""
    lgain, xi, a_lin = design_gains(None, POLES[profile])
    stored = detector_gains.GAINS[profile]
    # the design's round-off (entries of 1e-11 that the stored module rounds to zero) aside
    assert np.array(stored["L"]) == pytest.approx(lgain, rel=1e-9, abs=1e-9)
    assert np.array(stored["Xi"]) == pytest.approx(xi, rel=1e-9, abs=1e-9)
    assert np.array(stored["noise_gain"]) == pytest.approx(noise_gains(a_lin, lgain), rel=1e-9,
                                                           abs=1e-9)
    assert tuple(stored["poles"]) == tuple(pole_list(POLES[profile]))


def test_residues_stay_near_zero_without_fault():
    hist = np.array(hover_loop(3.0, ref_x=1.0))  # a 1 m step: a real manoeuvre
    res = hist[:, [0, 1, 3, 4, 5]]
    assert np.abs(res).max() < 1e-5
    assert hist[:, OUT["fault"]].max() == 0
    assert hist[:, OUT["flag1"]].min() == 1 and hist[:, OUT["flag2"]].min() == 1
    assert hist[:, OUT["alpha_hat[1]"]:OUT["alpha_hat[4]"] + 1].max() < 0.01


def test_estimate_converges_to_a_held_loss():
    hist = np.array(hover_loop(3.0, alpha=[0.0, 0.0, 0.4, 0.0]))
    a = hist[-500:, OUT["alpha_hat[1]"]:OUT["alpha_hat[4]"] + 1]
    assert a[:, 2].mean() == pytest.approx(0.4, abs=0.02)
    assert np.abs(a[:, [0, 1, 3]]).max() < 0.05
    assert hist[:, OUT["rotor"]].max() == 0  # 40 %: never isolated


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_total_loss_is_isolated_fast(rotor):
    alpha = [0.0] * 4
    alpha[rotor - 1] = 1.0
    hist = np.array(hover_loop(0.3, alpha=alpha))
    isolated = np.nonzero(hist[:, OUT["rotor"]] != 0)[0]
    assert isolated.size and hist[isolated[0], OUT["rotor"]] == rotor
    assert (isolated[0] + 1) * DT <= 0.05
    assert hist[isolated[0], OUT["fault"]] == 1


def test_a_moment_gust_raises_the_alarm_but_isolates_nothing():
    hist = np.array(hover_loop(1.5, wind_moment=[0.15, 0.0, 0.0]))
    assert hist[:, OUT["flag1"]].min() == 0
    assert hist[:, OUT["rotor"]].max() == 0
    assert hist[-1, OUT["fault"]] == 0  # pulled back within the constant gust


@pytest.mark.parametrize("fault,flag1,flag2,normal,expect_fault", [
    (0, 1, 1, 0.0, 0), (0, 0, 1, 0.0, 1), (0, 1, 0, 0.0, 1), (0, 0, 0, 0.0, 1),
    (1, 0, 1, 0.3, 1), (1, 1, 0, 0.3, 1), (1, 1, 1, 0.3, 1), (1, 1, 1, 0.4995, 0),
])
def test_table1_truth_table(fault, flag1, flag2, normal, expect_fault):
    f, rotor, nt, cleared = decide(fault, 0, normal, flag1, flag2, (0.0,) * 4, 1e-3, 0.5, 0.8)
    assert f == expect_fault
    assert cleared == (fault == 1 and expect_fault == 0)
    if fault == 1 and not (flag1 and flag2):
        assert nt == 0.0  # any flag at fault restarts the 0.5 s count


def test_isolation_rule():
    a = (0.1, 0.85, 0.3, 0.0)
    assert decide(0, 0, 0.0, 0, 1, a, 1e-3, 0.5, 0.8)[1] == 2
    assert decide(0, 0, 0.0, 1, 1, a, 1e-3, 0.5, 0.8)[1] == 0   # no decision, no isolation
    assert decide(1, 0, 0.0, 0, 1, (0.5, 0.7, 0, 0), 1e-3, 0.5, 0.8)[1] == 0
    assert decide(1, 3, 0.0, 0, 1, a, 1e-3, 0.5, 0.8)[1] == 3   # held once isolated
    assert decide(1, 3, 0.4999, 1, 1, a, 1e-3, 0.5, 0.8)[:2] == (0, 0)


@pytest.mark.parametrize("alpha_hat,expect", [
    ((0.1, 0.66, 0.05, 0.2), 2),     # above the threshold, 0.46 ahead of the next
    ((0.1, 0.66, 0.05, 0.35), 2),    # just past the margin
    ((0.1, 0.66, 0.05, 0.37), 0),    # a second estimate close behind (a gust moves two)
    ((0.1, 0.64, 0.05, 0.0), 0),     # below the threshold
    ((0.45, 0.95, 0.6, 0.3), 2),     # far above, ahead of all by at least the margin
])
def test_isolation_margin(alpha_hat, expect):
    """One rotor is isolated only when its estimate is past the threshold and leads every
    other estimate by the margin."""
    assert decide(1, 0, 0.0, 0, 1, alpha_hat, 1e-3, 0.5, 0.65, 0.3)[1] == expect


def test_state_round_trip():
    det = FaultDetector()
    det.reset()
    for k in range(30):
        det.u[12:16] = [1.0, 2.0, 1.5, 1.7]
        det.step(k * DT, DT)
    other = FaultDetector()
    other.set_state(det.get_state())
    for d in (det, other):
        for k in range(30, 60):
            d.step(k * DT, DT)
    assert det.y == other.y


def _reference_model(xh, x, f, alpha_hat, p):
    """eqs. (33)/(40) without L through rigidbody's helpers: B(x) Lambda (I - alpha) F column
    by column, h(x_hat) term by term."""
    import math

    phi, theta, psi = x[0], x[1], x[2]
    zx, zy, zz = body_z_axis(phi, theta, psi)
    out = list(xh[6:12])
    pr, qr, rr = body_rates(xh[0], xh[1], xh[6], xh[7], xh[8])
    h_rot = -sum(YAW_SIGN[i] * p.I_rotor * math.sqrt(f[i] / p.k_f) for i in range(4))
    gx, gy, gz = gyro(pr, qr, rr, p.J_x, p.J_y, p.J_z, h_rot)
    b = h_times(xh[0], xh[1], -(gx + p.drag_p * pr) / p.J_x, -(gy + p.drag_q * qr) / p.J_y,
                -(gz + p.drag_r * rr) / p.J_z)
    a = hdot_omega(xh[0], xh[1], xh[6], xh[7], xh[8])
    out += [a[0] + b[0], a[1] + b[1], a[2] + b[2], -p.drag_x * xh[9] / p.mass,
            -p.drag_y * xh[10] / p.mass, p.g - p.drag_z * xh[11] / p.mass]
    for i in range(4):
        col = h_times(phi, theta, ROLL_SIGN[i] * p.l_w / p.J_x, PITCH_SIGN[i] * p.l_l / p.J_y,
                      YAW_SIGN[i] * p.mu / p.J_z) + (-zx / p.mass, -zy / p.mass, -zz / p.mass)
        w = (1.0 - alpha_hat[i]) * f[i]
        for k in range(6):
            out[6 + k] += col[k] * w
    return out


def test_the_observer_model_matches_the_shared_helpers():
    """rates/model_derivative (the 1 ms loop's form) equal the model written out column by
    column with rigidbody's helpers."""
    import random

    c = body_constants(DEFAULT_DETECTOR)
    rng = random.Random(5)
    for _ in range(50):
        x = [rng.uniform(-0.7, 0.7) for _ in range(3)] + [rng.uniform(-3, 3) for _ in range(9)]
        xh = [v + rng.uniform(-0.05, 0.05) for v in x]
        f = [rng.uniform(0, 6) for _ in range(4)]
        a = [rng.uniform(0, 1) for _ in range(4)]
        want = _reference_model(xh, x, f, a, DEFAULT_DETECTOR)
        assert model_derivative(xh, x, f, a, c) == pytest.approx(want, rel=1e-12, abs=1e-12)
        w = [(1 - ai) * fi for ai, fi in zip(a, f)]
        h = -sum(YAW_SIGN[i] * c.ip_kf * (f[i] ** 0.5) for i in range(4))
        assert xh[6:12] + rates(xh, measured_terms(x), w, h, c) == pytest.approx(
            want, rel=1e-12, abs=1e-12)
