"""The detector and the controller under realistic sensors (the sensor issue's acceptance).

Every flight is the 20 s square course, in-process (the engines are bit-identical:
test_engine_equivalence.py). At the default ``mocap`` sensors: no alarm in 20 fault-free seeds,
the tracking RMS on the true state <= 0.05 m; a total loss of each rotor at four onsets found on
the right rotor within 50 ms, the course completed with a largest error <= 1.5 m and a final
distance <= 0.1 m; the gust's alarms over within 0.6 s of its end; 20 % loss of effectiveness no
alarm, 60 % every alarm pulled back. At twice every sigma (the detector told so) and with 10 ms of
latency on every channel (the detector told so): no false alarm in 20 seeds, a total loss found
within 80 ms on the right rotor. Outdoors: no false alarm, a total loss found within 100 ms on the
right rotor, course completed, final distance <= 0.5 m. With ideal sensors: the noise-free
detector's 23 ms (22 ms before the sensors added their communication step).
"""
from __future__ import annotations

import json
import multiprocessing
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from quadfdi.orchestrator.paths import SYSTEM_DIR

pytestmark = pytest.mark.slow

SEEDS = range(20)
ONSETS = (3.0, 7.0, 11.0, 15.0)  # two seconds after each waypoint switch
#: twice every sigma of mocap, and the detector told so
TWICE = {"sensors.scale": 2.0, "detector.sigma_eta": [0.004] * 3,
         "detector.sigma_pos": [0.002] * 3, "detector.sigma_eta_dot": [0.02] * 3,
         "detector.sigma_vel": [0.02] * 3}
#: 10 ms of latency on every channel, and the detector (one more: the sensor's step) and the
#: controller's fault mode told so
LATENCY = {"sensors.latency": 10, "detector.measurement_delay": 11, "controller.latency_comp": 10}
GUST = [{"time": 1.0, "variable": "wind_force[1]", "value": 2.0},
        {"time": 1.0, "variable": "wind_moment[1]", "value": 0.15},
        {"time": 2.0, "variable": "wind_force[1]", "action": "reset"},
        {"time": 2.0, "variable": "wind_moment[1]", "action": "reset"}]


def _scenario(rotor=0, onset=0.0, severity=1.0, seed=0, parameters=None, profile=None,
              events=()):
    sc = {"end": 20.0, "seed": seed, "system": str(SYSTEM_DIR),
          "defaults": {"model": "plant", "action": "override"},
          "events": ([{"time": onset, "variable": f"alpha[{rotor}]", "value": severity}]
                     if rotor else []) + list(events),
          "parameters": dict(parameters or {})}
    if profile:
        sc["profiles"] = profile
    return sc


def _run(sc: dict) -> dict:
    from quadfdi.orchestrator.run import run_scenario

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.json"
        path.write_text(json.dumps(sc))
        return run_scenario(path, engine="inprocess", quiet=True, plots=False)


def _cases() -> dict:
    cases = {}
    for name, par, prof, n in (("mocap", {}, None, 20), ("twice", TWICE, None, 20),
                               ("latency", LATENCY, None, 20), ("outdoor", {}, "outdoor", 10)):
        for seed in range(n):
            cases[(name, "free", seed)] = _scenario(seed=seed, parameters=par, profile=prof)
        onsets = ONSETS if name == "mocap" else ONSETS[:1]
        for rotor in (1, 2, 3, 4):
            for onset in onsets:
                cases[(name, "loss", rotor, onset)] = _scenario(rotor, onset, seed=rotor,
                                                               parameters=par, profile=prof)
    cases[("mocap", "gust")] = _scenario(events=GUST)
    cases[("mocap", "loe", 0.2)] = _scenario(2, 3.0, 0.2)
    cases[("mocap", "loe", 0.6)] = _scenario(2, 3.0, 0.6)
    for rotor in (1, 2, 3, 4):
        cases[("ideal", "loss", rotor, 3.0)] = _scenario(rotor, 3.0, profile="ideal")
    return cases


@pytest.fixture(scope="module")
def flights():
    cases = _cases()
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return dict(zip(cases, pool.map(_run, cases.values())))


def _free(flights, name):
    return [s for k, s in flights.items() if k[:2] == (name, "free")]


def _losses(flights, name):
    return [(k, s) for k, s in flights.items() if k[:2] == (name, "loss")]


@pytest.mark.parametrize("name", ["mocap", "twice", "latency", "outdoor"])
def test_no_false_alarm_in_fault_free_flights(flights, name):
    free = _free(flights, name)
    assert len(free) == (10 if name == "outdoor" else 20)
    assert [s["alarms"] for s in free if s["alarms"]] == []
    assert all(s["status"] == "completed" for s in free)
    if name == "mocap":
        assert max(s["tracking"]["rms"] for s in free) <= 0.05


@pytest.mark.parametrize("name, delay", [("mocap", 0.05), ("twice", 0.08), ("latency", 0.08),
                                         ("outdoor", 0.1)])
def test_a_total_loss_is_found_on_the_right_rotor_in_time(flights, name, delay):
    losses = _losses(flights, name)
    assert len(losses) == (16 if name == "mocap" else 4)
    for (_, _, rotor, onset), s in losses:
        assert s["status"] == "completed", (rotor, onset, s.get("reason"))
        assert s["detection"] is not None and s["detection"]["rotor"] == rotor, (rotor, onset)
        assert s["detection"]["delay"] <= delay, (rotor, onset, s["detection"])
        if name == "mocap":
            assert s["tracking"]["max_after_fault"] <= 1.5, (rotor, onset)
            assert s["tracking"]["final"] <= 0.1, (rotor, onset)
        if name == "outdoor":
            assert s["tracking"]["final"] <= 0.5, (rotor, onset)


def test_the_gusts_alarms_end_within_0_6_s_after_it(flights):
    s = flights[("mocap", "gust")]
    assert s["status"] == "completed" and s["detection"] is None
    assert all(off is not None and off <= 2.0 + 0.6 for _, off in s["alarms"]), s["alarms"]


def test_partial_losses_raise_no_lasting_alarm(flights):
    loe20, loe60 = flights[("mocap", "loe", 0.2)], flights[("mocap", "loe", 0.6)]
    assert loe20["alarms"] == [] and loe20["detection"] is None
    # a 60 % loss is isolated (its estimate passes 0.65, 0.3 ahead of the others) and flown on
    # what is left of the rotor; the decision still clears: no lasting alarm
    assert loe60["detection"]["rotor"] == 2
    assert all(off is not None for _, off in loe60["alarms"]), loe60["alarms"]
    assert loe60["tracking"]["final"] <= 0.1


def test_ideal_sensors_give_the_noise_free_numbers(flights):
    for (_, _, rotor, _), s in _losses(flights, "ideal"):
        assert s["detection"]["rotor"] == rotor
        assert s["detection"]["delay"] == pytest.approx(0.020, abs=0.002)
