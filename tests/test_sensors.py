"""The sensor component: noise, bias, bias drift and latency per channel, seeded and exact."""
from __future__ import annotations

import dataclasses
import math
import statistics

import pytest

from quadfdi.components.params import ParameterError, with_values
from quadfdi.components.sensors import IDEAL, MOCAP, OUTDOOR, PROFILES, Sensors, SensorParams

DT = 1e-3
TRUTH = [0.01 * (c + 1) for c in range(12)]


def _run(params, n, truth=lambda k: TRUTH):
    s = Sensors(params)
    s.u[:] = truth(0)
    s.reset()
    rows = []
    for k in range(n):
        s.u[:] = truth(k)
        s.step(k * DT, DT)
        rows.append(list(s.y))
    return s, rows


def test_ideal_passes_the_truth_one_step_later():
    ramp = lambda k: [v + k for v in TRUTH]  # noqa: E731
    _, rows = _run(IDEAL, 5, ramp)
    assert rows == [ramp(k) for k in range(5)]  # the output after the step from t_k is truth(t_k)


def test_white_noise_has_the_specified_sigma_and_no_mean():
    _, rows = _run(MOCAP, 20000)
    sig = [0.002] * 3 + [0.001] * 3 + [0.01] * 3 + [0.01] * 3
    for c in range(12):
        e = [r[c] - TRUTH[c] for r in rows]
        assert statistics.pstdev(e) == pytest.approx(sig[c], rel=0.03)
        assert abs(statistics.fmean(e)) < 4 * sig[c] / math.sqrt(len(e))


def test_bias_drift_is_gauss_markov_with_its_sigma_and_correlation_time():
    p = dataclasses.replace(IDEAL, bias_pos=(0.1, 0.0, 0.0), drift_sigma_pos=(0.0, 0.05, 0.0),
                            drift_tau_pos=(1.0, 0.2, 1.0))
    _, rows = _run(p, 200_000)
    assert {round(r[3] - TRUTH[3], 12) for r in rows} == {0.1}  # a constant bias, no noise
    d = [r[4] - TRUTH[4] for r in rows]
    assert statistics.pstdev(d) == pytest.approx(0.05, rel=0.1)
    lag = round(0.2 / DT)  # at one correlation time the autocorrelation is exp(-1)
    rho = statistics.correlation(d[:-lag], d[lag:])
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)


def test_latency_delays_by_whole_steps_per_channel():
    p = dataclasses.replace(IDEAL, latency_eta=(0, 3, 0), latency_vel=(0, 0, 50))
    ramp = lambda k: [float(k)] * 12  # noqa: E731
    _, rows = _run(p, 80, ramp)
    for k in (10, 60, 79):
        assert rows[k][0] == k and rows[k][1] == k - 3
    assert [rows[k][11] for k in (49, 50, 51, 79)] == [0.0, 0.0, 1.0, 29.0]
    # one latency for every channel, added to each channel's own
    _, rows = _run(dataclasses.replace(p, latency=2), 80, ramp)
    assert (rows[60][0], rows[60][1], rows[60][11]) == (58.0, 55.0, 8.0)


def test_streams_are_per_channel_seeded_and_deterministic():
    _, a = _run(MOCAP, 200)
    _, b = _run(MOCAP, 200)
    assert a == b
    _, c = _run(dataclasses.replace(MOCAP, seed=1), 200)
    assert all(x[0] != y[0] for x, y in zip(a, c))
    # the noise of channel 1 does not change when another channel's noise does
    _, d = _run(dataclasses.replace(MOCAP, sigma_vel=(0.5, 0.5, 0.5)), 200)
    assert [r[0] for r in a] == [r[0] for r in d]


def test_scale_multiplies_every_sigma_and_zero_is_ideal():
    _, a = _run(MOCAP, 300)
    _, z = _run(dataclasses.replace(MOCAP, scale=0.0), 300)
    _, ideal = _run(IDEAL, 300)
    assert z == ideal
    _, b = _run(dataclasses.replace(MOCAP, scale=2.0), 300)
    assert [y[0] - TRUTH[0] for y in b] == pytest.approx([2 * (x[0] - TRUTH[0]) for x in a],
                                                          rel=1e-12)


def test_state_round_trip_continues_the_same_draws():
    s, _ = _run(dataclasses.replace(MOCAP, latency_pos=(2, 2, 2), drift_sigma_eta=(0.01,) * 3),
                100)
    other = Sensors(s.params)
    other.set_state(s.get_state())
    for k in range(100, 150):
        for x in (s, other):
            x.u[:] = TRUTH
            x.step(k * DT, DT)
        assert s.y == other.y


def test_profiles_are_the_issue_numbers():
    assert set(PROFILES) == {"ideal", "mocap", "outdoor"} and PROFILES["mocap"] == MOCAP
    assert MOCAP.sigma_eta == (0.002,) * 3 and MOCAP.sigma_pos == (0.001,) * 3
    assert OUTDOOR.sigma_pos == (0.3, 0.3, 0.5) and OUTDOOR.sigma_vel == (0.05,) * 3
    assert all(v == 0 for g in ("eta", "pos", "eta_dot", "vel")
               for v in getattr(IDEAL, f"sigma_{g}"))


@pytest.mark.parametrize("name, value", [("sigma_pos[1]", -0.1), ("latency_eta[2]", -1),
                                         ("drift_tau_vel[3]", 0.0), ("scale", -1.0),
                                         ("latency_pos[1]", 1.5)])
def test_bad_values_are_refused(name, value):
    with pytest.raises(ParameterError, match=name.split("[")[0]):
        Sensors(with_values(SensorParams(), {name: value}))
