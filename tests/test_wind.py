"""The wind: mean plus a 1-cosine gust (zero outside, full amplitude in the middle) and seeded,
reproducible Gauss-Markov turbulence."""
from __future__ import annotations

import json
import statistics

import pytest

from quadfdi.components.wind import CALM, Wind, WindParams, gust_shape

GUST = WindParams(force_mean=(0.5, 0.0, 0.0), moment_mean=(0.0, 0.0, 0.01),
                  gust_force=(3.0, -1.0, 0.0), gust_moment=(0.02, 0.0, 0.0),
                  gust_start=1.0, gust_duration=1.0)


def _series(w: Wind, t_end: float, dt: float) -> list[list[float]]:
    out = [list(w.y)]
    for k in range(round(t_end / dt)):
        w.step(k * dt, dt)
        out.append(list(w.y))
    return out


def test_calm_is_zero():
    rows = _series(Wind(CALM), 1.0, 0.01)
    assert all(r == [0.0] * 6 for r in rows)


def test_gust_shape_zero_outside_peak_in_the_middle():
    rows = _series(Wind(GUST), 3.0, 0.001)
    t = [k * 0.001 for k in range(len(rows))]
    for k, r in enumerate(rows):
        if t[k] < 1.0 - 1e-12 or t[k] > 2.0 + 1e-12:
            assert r == [0.5, 0.0, 0.0, 0.0, 0.0, 0.01]
    mid = rows[1500]
    assert mid[:3] == pytest.approx([3.5, -1.0, 0.0])
    assert mid[3:] == pytest.approx([0.02, 0.0, 0.01])
    quarter = rows[1250]
    assert quarter[0] == pytest.approx(0.5 + 1.5)  # (1 - cos(pi/2)) / 2 = 1/2
    assert rows[1250][0] == pytest.approx(rows[1750][0])  # symmetric
    assert max(r[0] for r in rows) == pytest.approx(3.5)


def test_gust_factor():
    assert gust_shape(0.99, 1.0, 1.0) == 0.0
    assert gust_shape(1.0, 1.0, 1.0) == 0.0
    assert gust_shape(1.5, 1.0, 1.0) == 1.0
    assert gust_shape(2.01, 1.0, 1.0) == 0.0
    assert gust_shape(1.5, 1.0, 0.0) == 0.0  # no gust


def test_outputs_after_step_belong_to_t_plus_dt():
    w = Wind(GUST)
    w.step(1.499, 0.001)
    assert w.y[0] == pytest.approx(3.5)


def test_turbulence_is_deterministic_per_seed_and_has_its_std():
    p = WindParams(turbulence_force=0.2, turbulence_tau=0.05, seed=42)
    a = _series(Wind(p), 100.0, 0.01)
    b = _series(Wind(p), 100.0, 0.01)
    c = _series(Wind(WindParams(turbulence_force=0.2, turbulence_tau=0.05, seed=43)), 1.0, 0.01)
    assert a == b
    assert a[:101] != c
    for axis in range(3):
        x = [r[axis] for r in a]
        assert statistics.pstdev(x) == pytest.approx(0.2, rel=0.1)
        assert abs(statistics.fmean(x)) < 0.03
    assert all(r[3:] == [0.0] * 3 for r in a)  # turbulence is a force only


def test_reset_restarts_the_sequence_and_state_resumes_it():
    p = WindParams(turbulence_force=0.3, seed=7)
    w = Wind(p)
    first = _series(w, 0.5, 0.01)
    w.reset()
    assert _series(w, 0.5, 0.01) == first
    saved = json.loads(json.dumps(w.get_state()))
    rest = _series(w, 0.5, 0.01)
    v = Wind(p)
    v.set_state(saved)
    assert _series(v, 0.5, 0.01) == rest
