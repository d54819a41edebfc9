"""libcosim (libcosimpy) as a second master: the same SSP system and scenario files give the same
time series as our master (``engine="cosim"``, the same FMUs through fmpy), step by step.

What lines up exactly (checked here): the first row (both record the outputs after
initialization at t = 0: the system has no direct feedthrough, so our master settles after one
pass and libcosim's five passes plus its transfer after fmi2ExitInitializationMode give the same
inputs), the step an event lands on (an event at t_k changes the inputs of the step starting at
t_k in both: libcosim's scenario manager runs before each step with integer-nanosecond times),
override / bias / reset semantics (reset of an unconnected input returns its start value), and
parameters and seed (scenario ``parameters`` as libcosim initial values, after the SSD's .ssv
bindings).

The clock lines up too: libcosim calls ``do_step(t_k, t_{k+1} - t_k)`` with t_k = k * 1_000_000
ns / 1e9 (its ``to_double_duration``), so its step size differs from 0.001 by up to one ulp of t.
Our master used to call ``do_step(k * dt, dt)``; those ulps grew through the closed loop after a
rotor loss to 1e-7, and the detector's constant-step check (then 1e-12 relative) refused
libcosim's step at 8.001 s. The master now keeps libcosim's integer-nanosecond clock and the
detector allows 1e-6 relative, and the two masters agree bit for bit.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from quadfdi.orchestrator.errors import SlaveError
from quadfdi.orchestrator.libcosim_reference import (NS, assemble_system, libcosim_scenario,
                                                     run_libcosim)
from quadfdi.orchestrator.run import run_scenario
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario

pytestmark = [pytest.mark.integration]

SCENARIOS = DEFAULT_SYSTEM / "scenarios"
TOL = 1e-9
EVENT_INPUTS = ("plant.alpha[2]", "plant.alpha[3]", "plant.wind_force[1]")

# the default scenario shortened to 4 s (rotor 2 lost at 3 s), the gust scenario to 3 s (gust
# 1-2 s), and a short one with parameters, seed, turbulence, a bias and a reset
CASES = {
    "rotor2_loss_4s": ("square_rotor2_loss.json", {"end": 4.0}),
    "gust_3s": ("square_gust.json", {"end": 3.0}),
    "parameters_bias_reset": (None, {
        "end": 0.3, "stepSize": 0.001, "seed": 3,
        "parameters": {"trajectory.n_waypoints": 1, "wind.turbulence_force": 0.3},
        "defaults": {"model": "plant", "action": "override"},
        "events": [{"time": 0.05, "variable": "wind_force[2]", "action": "bias", "value": 0.4},
                   {"time": 0.1, "variable": "alpha[3]", "value": 0.5},
                   {"time": 0.2, "variable": "alpha[3]", "action": "reset"},
                   {"time": 0.25, "variable": "wind_force[2]", "action": "reset"}]}),
}


def _write_case(folder: Path, name: str) -> Path:
    base, changes = CASES[name]
    data = json.loads((SCENARIOS / base).read_text()) if base else {}
    data.update(changes)
    path = folder / f"{name}.json"
    path.write_text(json.dumps(data, indent=1))
    return path


def _read_csv(path: Path) -> tuple[list[float], dict[str, list[float]]]:
    with path.open() as f:
        rows = csv.reader(f)
        names = next(rows)
        cols = list(zip(*[[float(v) for v in row] for row in rows]))
    return list(cols[0]), {n: list(c) for n, c in zip(names[1:], cols[1:])}


def _compare(a: tuple, b: tuple) -> tuple[float, tuple | None]:
    """(largest |difference|, first (step, time, variable, a, b) differing by more than TOL)."""
    (ta, va), (tb, vb) = a, b
    assert ta == tb, "different time grids"
    assert set(va) <= set(vb), f"variables missing: {sorted(set(va) - set(vb))}"
    worst, first = 0.0, None
    for k in range(len(ta)):
        for name in va:
            d = abs(va[name][k] - vb[name][k])
            worst = max(worst, d)
            if d > TOL and first is None:
                first = (k, ta[k], name, va[name][k], vb[name][k])
    return worst, first


@pytest.fixture(scope="module")
def system(fmu_dir, tmp_path_factory):
    return fmu_dir, assemble_system(fmu_dir, dest=tmp_path_factory.mktemp("libcosim_system"))


@pytest.fixture(scope="module")
def runs(system, tmp_path_factory):
    """For each case: libcosim and our master (results.csv)."""
    fmu_dir, folder = system
    work = tmp_path_factory.mktemp("libcosim_cases")
    out = {}
    for name in CASES:
        path = _write_case(work, name)
        rep = run_scenario(path, engine="cosim", out=work / name, quiet=True, plots=False,
                           fmu_dir=fmu_dir)
        assert rep["status"] == "completed"
        plain = _read_csv(work / name / "results.csv")
        # every output our master recorded, and the inputs the events change (to see the step
        # an event lands on)
        t, lc = run_libcosim(folder, path, variables=[*plain[1], *EVENT_INPUTS])
        inputs = {n: lc.pop(n) for n in EVENT_INPUTS}
        out[name] = {"libcosim": (t, lc), "inputs": inputs, "plain": plain, "path": path}
    return out


# --- the libcosim-only scenario copy ----------------------------------------------------------
def test_libcosim_copy_of_a_scenario(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({
        "stepSize": 0.001, "seed": 1, "description": "x",
        "events": [
            {"time": 10.000000009, "model": "plant", "variable": "alpha[1]",  # 9 ns off grid
             "action": "override", "value": 0.5},
            {"time": 10.0, "model": "plant", "variable": "alpha[1]", "action": "bias",
             "value": 0.25},  # same input, same step: the later one stands
            {"time": 1.001, "model": "controller", "variable": "fault", "action": "override",
             "value": 1.0},
            {"time": 2.0, "model": "controller", "variable": "fault", "action": "reset"}]}))
    sc = load_scenario(path)
    lc = libcosim_scenario(sc)
    assert lc["end"] == sc.end == 20.0  # the SSD's stopTime, written out for libcosim
    assert set(lc) == {"end", "events"}
    assert [(e["model"], e["variable"], e["action"], e.get("value")) for e in lc["events"]] == [
        ("controller", "fault", "override", 1), ("controller", "fault", "reset", None),
        ("plant", "alpha[1]", "bias", 0.25)]
    assert isinstance(lc["events"][0]["value"], int)
    # libcosim truncates seconds to whole nanoseconds: each time lands on its own grid step
    assert [int(e["time"] * NS) for e in lc["events"]] == [1_001_000_000, 2_000_000_000,
                                                           10_000_000_000]


def test_grid_times_survive_libcosim_truncation():
    from quadfdi.orchestrator.libcosim_reference import _grid_time

    assert all(int(_grid_time(k, 0.001) * NS) == k * 1_000_000 for k in range(0, 20001))


# --- agreement --------------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(CASES))
def test_libcosim_equals_master(runs, case):
    r = runs[case]
    assert r["plain"][0] == r["libcosim"][0]
    assert set(r["plain"][1]) == set(r["libcosim"][1])
    worst, first = _compare(r["plain"], r["libcosim"])
    assert first is None and worst <= TOL, f"first difference {first}, largest {worst:.3g}"


def test_first_row_and_the_step_an_event_lands_on(runs):
    r = runs["rotor2_loss_4s"]
    (t, lc), (_, plain), inputs = r["libcosim"], r["plain"], r["inputs"]
    assert t[0] == 0.0 and t[3000] == 3.0 and t[-1] == 4.0
    # row 0: the outputs after initialization, identical in both masters
    assert {n: v[0] for n, v in lc.items()} == {n: v[0] for n, v in plain.items()}
    # the loss at 3 s is an input of the step starting at 3 s: seen first in the row at 3.001 s
    alpha = inputs["plant.alpha[2]"]
    assert alpha[3000] == 0.0 and alpha[3001] == 1.0
    for series in (lc, plain):
        assert series["plant.thrust[2]"][3000] > 0.0 and series["plant.thrust[2]"][3001] == 0.0
    g = runs["gust_3s"]["inputs"]["plant.wind_force[1]"]  # override 1-2 s, then the wind's 0
    assert g[1000] == 0.0 and g[1001] == 2.0 and g[2000] == 2.0 and g[2001] == 0.0
    a3 = runs["parameters_bias_reset"]["inputs"]["plant.alpha[3]"]  # reset: the start value
    assert a3[100] == 0.0 and a3[101] == 0.5 and a3[200] == 0.5 and a3[201] == 0.0


def test_libcosim_accepts_our_scenario_file_as_it_is(runs, system):
    """libcosim's parser ignores stepSize, parameters, seed, description, system: handed the
    original file it runs the same events as our normalized copy. By default every output is
    recorded, under the names of our master's results.csv."""
    r = runs["parameters_bias_reset"]
    _, folder = system
    times, series = run_libcosim(folder, r["path"], scenario_file=r["path"])
    assert list(series) == list(r["plain"][1])  # same names, same order
    assert (times, series) == r["libcosim"]


# --- failures ---------------------------------------------------------------------------------
def test_a_failed_step_names_the_slave_and_time(system, tmp_path):
    _, folder = system
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({
        "end": 0.05, "stepSize": 0.001,
        "events": [{"time": 0.01, "model": "plant", "variable": "alpha[2]",
                    "action": "bias", "value": 1.5}]}))  # the plant allows [0, 1]
    with pytest.raises(SlaveError) as e:
        run_libcosim(folder, path)
    assert e.value.slave == "plant" and e.value.time == pytest.approx(0.01)
    # the FMU returns fmi2Error (it was fmi2Discard, which libcosim reported as "Step not
    # complete"): libcosim now passes on the FMU's own message
    assert "Model error: input plant.alpha[2] = 1.5 is not allowed: within [0, 1]" in \
        e.value.message


def test_an_unknown_variable_is_refused_before_libcosim_sees_it(system, tmp_path):
    from quadfdi.orchestrator.errors import InputFileError

    _, folder = system
    path = tmp_path / "unknown.json"
    path.write_text(json.dumps({"end": 0.01, "events": [
        {"time": 0.0, "model": "plant", "variable": "alpha[9]", "action": "override",
         "value": 1.0}]}))
    with pytest.raises(InputFileError, match=r"events\[0\]\.variable"):
        run_libcosim(folder, path)


@pytest.mark.slow
def test_libcosim_runs_the_whole_default_scenario(system, tmp_path):
    """The shipped default scenario, 20 s, every output: libcosim equals our master."""
    fmu_dir, folder = system
    path = SCENARIOS / "square_rotor2_loss.json"
    rep = run_scenario(path, engine="cosim", out=tmp_path, quiet=True, plots=False,
                       fmu_dir=fmu_dir)
    ours = _read_csv(tmp_path / "results.csv")
    theirs = run_libcosim(folder, path, variables=list(ours[1]))
    assert rep["status"] == "completed" and theirs[0][-1] == 20.0
    worst, first = _compare(ours, theirs)
    assert first is None and worst <= TOL, f"first difference {first}, largest {worst:.3g}"
