"""Campaigns (``quadfdi sweep``): the spec's checks, its size before any case is generated, case
generation on demand, the results table, its report and studies. Running one (1 vs 2 workers,
Dask): ``test_campaign_runs.py``; the faults a campaign must survive: ``test_campaign_faults.py``
and ``test_campaign_folder.py``."""
from __future__ import annotations

import json

import pytest

from quadfdi.orchestrator.campaign import SUMMARY_COLUMNS, load_spec, read_progress, summary_row
from quadfdi.orchestrator.campaign.report import format_summary, tradeoff, write_report
from quadfdi.orchestrator.campaign.study import rate_interval, study, varied_factors
from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.errors import InputFileError

from campaign_helpers import NOMINAL, SPEC, spec_file

# ------------------------------------------------------------------------------ spec and cases

def test_cases_are_generated_deterministically(tmp_path):
    spec = load_spec(spec_file(tmp_path))
    again = load_spec(spec_file(tmp_path))
    assert [c.scenario for c in spec.cases] == [c.scenario for c in again.cases]
    assert [c.id for c in spec.cases] == [f"c{i:04d}" for i in range(6)]
    assert [c.block for c in spec.cases] == ["faults"] * 4 + ["gusts"] * 2
    # the grid: the last factor varies fastest
    assert [(c.factors["fault.rotor"], c.factors["fault.loe"]) for c in spec.cases[:4]] == \
        [(1, 0.5), (1, 1.0), (2, 0.5), (2, 1.0)]
    seeds = [c.seed for c in spec.cases]
    assert len(set(seeds)) == 6 and all(c.scenario["seed"] == c.seed for c in spec.cases)
    assert [c.seed for c in load_spec(spec_file(tmp_path, seed=12)).cases] != seeds
    fault = spec.cases[1].scenario["events"]
    assert fault == [{"time": 1.0, "model": "plant", "variable": "alpha[1]",
                      "action": "override", "value": 1.0}]
    # a gust: overrides at t0 on force and moment (x, y by direction), resets at t0 + duration
    g = spec.cases[4]
    t0, d = g.factors["gust.time"], g.factors["gust.direction"]
    assert 0.5 <= t0 <= 1.5 and t0 == round(t0, 3) and 0 <= d <= 360
    evs = g.scenario["events"]
    import math
    over = {e["variable"]: e["value"] for e in evs if e["action"] == "override"}
    assert over["wind_force[1]"] == pytest.approx(2.0 * math.cos(math.radians(d)))
    assert over["wind_force[2]"] == pytest.approx(2.0 * math.sin(math.radians(d)))
    assert over["wind_moment[1]"] == pytest.approx(0.15 * math.cos(math.radians(d)))
    assert all(e["time"] == t0 for e in evs if e["action"] == "override")
    assert {e["variable"] for e in evs if e["action"] == "reset"} == set(over)
    assert all(e["time"] == round(t0 + 0.5, 9) for e in evs if e["action"] == "reset")
    assert g.factors["fault.rotor"] is None  # the fault columns: none in a fault-free flight
    assert spec.factor_names[:3] == ("fault.rotor", "fault.time", "fault.loe")


def test_parameter_factors_and_paired_draws(tmp_path):
    path = spec_file(tmp_path, blocks=None, grid={"detector.isolation_threshold": [0.5, 0.9],
                                              "plant.pos0[1]": [0.0, 0.1]},
                 random={"n": 2, "paired": True,
                         "factors": {"plant.m_body": {"normal": [0.68, 0.01]}}})
    spec = load_spec(path)
    assert len(spec.cases) == 8
    params = spec.cases[3].scenario["parameters"]
    assert params["detector.isolation_threshold"] == 0.5 and params["plant.pos0[1]"] == 0.1
    # paired: every grid point sees the same two draws
    masses = [c.factors["plant.m_body"] for c in spec.cases]
    assert masses[0::2] == [masses[0]] * 4 and masses[1::2] == [masses[1]] * 4
    assert masses[0] != masses[1]


@pytest.mark.parametrize("change, field, allowed", [
    ({"bogus": 1}, "bogus", "one of the keys"),
    ({"base": "missing.json"}, "base", "an existing scenario file"),
    ({"seed": -1}, "seed", "an integer >= 0"),
    ({"end": 2.0005}, "end", "a multiple of the base's stepSize"),
    ({"blocks": None, "grid": {"fault.rotor": [1, 2]}}, "(top level)",
     "fault.rotor, fault.time and fault.loe together (missing fault.time, fault.loe)"),
    ({"blocks": None, "grid": {"plant.m_bogus": [1]}}, "grid['plant.m_bogus']",
     "a parameter of plant"),
    ({"blocks": None, "grid": {"nothing.x": [1]}}, "grid['nothing.x']",
     "a parameter component.name of one of the components"),
    ({"blocks": None, "grid": {"plant.m_body": [0.7, -1.0]}}, "grid['plant.m_body']",
     "plant.m_body within (0, inf]"),
    ({"blocks": None, "grid": {"fault.rotor": [5], "fault.time": [1.0], "fault.loe": [1.0]}},
     "grid['fault.rotor']", "a rotor 1..4, or 0 for no fault"),
    ({"blocks": None, "grid": {"fault.loe": {"linspace": [0, 1]}}}, "grid['fault.loe'].linspace",
     "[first, last, count]"),
    ({"blocks": None, "random": {"n": 2, "factors": {"gust.time": {"beta": [1, 2]}}}},
     "random.factors['gust.time']", '{"uniform": [lo, hi]}'),
    ({"blocks": None, "grid": {"gust.speed": [1]}}, "grid['gust.speed']", "one of gust.time"),
    ({"blocks": [{"name": "a", "grid": {"plant.m_body": [0.7]},
                  "fixed": {"plant.m_body": 0.7}}]}, "blocks[0].fixed['plant.m_body']",
     "a factor that is not also in grid"),
])
def test_bad_specs_name_the_field(tmp_path, change, field, allowed):
    data = {**SPEC, **change}
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputFileError) as e:
        load_spec(path)
    assert e.value.file == str(path) and e.value.field == field, str(e.value)
    assert allowed in e.value.allowed, str(e.value)


def test_a_spec_is_sized_before_it_is_expanded(tmp_path, capsys):
    """A grid of 10^7 cases is refused with its count before any case exists; allowed, its
    cases are generated on demand: memory does not grow with the grid."""
    import tracemalloc

    path = spec_file(tmp_path, "big.json", blocks=None, grid={
        "fault.rotor": [1, 2, 3, 4], "fault.time": {"linspace": [0.5, 2.0, 1000]},
        "fault.loe": {"linspace": [0.01, 1.0, 2500]}})
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"quadfdi sweep: error: {path}: (cases) = 10000000 is not allowed: at most "
                   "100000 cases (grid 4 x 1000 x 2500 x 1 sample); allow more with --max-cases "
                   "N (max_cases)"]
    assert not out.exists()
    tracemalloc.start()
    try:
        spec = load_spec(path, max_cases=10**7)
        last, some = spec.cases[-1], spec.cases[5_000_123]
        it = iter(spec.cases)
        first = [next(it) for _ in range(3)]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # a list of the cases would take gigabytes
    assert len(spec.cases) == 10**7 and last.id == "c9999999"
    assert last.factors == {"fault.rotor": 4, "fault.time": 2.0, "fault.loe": 1.0}
    # index 5 000 123 = rotor 3 (x 2 500 000), onset 0 (x 2500), loss 123
    import numpy as np

    assert some.factors == {"fault.rotor": 3, "fault.time": 0.5,
                            "fault.loe": float(round(np.linspace(0.01, 1.0, 2500)[123], 12))}
    assert [c.id for c in first] == ["c0000000", "c0000001", "c0000002"]
    assert first[1] == spec.cases[1]


def test_max_cases_counts_every_block(tmp_path, capsys):
    with pytest.raises(InputFileError) as e:
        load_spec(spec_file(tmp_path), max_cases=5)
    assert e.value.field == "(cases)" and e.value.value == 6
    assert e.value.allowed.startswith("at most 5 cases (faults: grid 2 x 2 x 1 sample; gusts: "
                                      "grid 1 point x 2 samples)")
    assert main(["sweep", str(spec_file(tmp_path)), "--out", str(tmp_path / "o"), "--quiet",
                 "--max-cases", "5"]) == 2
    assert "(cases) = 6 is not allowed: at most 5 cases" in capsys.readouterr().err


def test_cases_on_demand_equal_the_cases_in_order(tmp_path):
    spec = load_spec(spec_file(tmp_path))
    in_order = list(spec.cases)
    assert [spec.cases[i] for i in range(len(spec.cases))] == in_order == spec.cases[:]
    assert spec.cases[-1] == in_order[-1] and spec.cases.id(4) == "c0004"


def test_linspace_values_are_numpys():
    import numpy as np

    from quadfdi.orchestrator.campaign.spec import Linspace

    for args in ((0.1, 1.0, 10), (0.0, 1.0, 1), (2.5, 11.5, 4), (-3.7, 42.1, 997), (1, 1, 5),
                 (1.0, 0.0, 3)):
        assert list(Linspace(*args)) == [float(round(v, 12)) for v in np.linspace(*args)], args


def test_the_spec_digest_names_what_the_cases_are_made_of(tmp_path):
    digest = load_spec(spec_file(tmp_path)).digest
    assert load_spec(spec_file(tmp_path, "b.json", description="other words")).digest == digest
    assert load_spec(spec_file(tmp_path, "c.json", seed=12)).digest != digest
    base = tmp_path / "base.json"
    # the same content elsewhere, described in other words: the same cases
    base.write_text(NOMINAL.read_text().replace('"Square course, no fault"', '"words"'))
    assert load_spec(spec_file(tmp_path, "d.json", base=str(base))).digest == digest
    base.write_text(NOMINAL.read_text().replace('"end": 20.0', '"end": 30.0'))
    assert load_spec(spec_file(tmp_path, "e.json", base=str(base))).digest != digest


def test_a_record_of_an_unfinished_case_is_not_a_finished_case(tmp_path):
    """Rows an earlier version wrote for cases its infrastructure did not finish (a lost
    scheduler, a worker that kept dying) are not finished cases: they run again."""
    log = tmp_path / "progress.jsonl"
    rows = [("c0000", "failed", "dask: FutureCancelledError: x cancelled for reason: "
             "scheduler-connection-lost."),
            ("c0001", "failed", "the worker process died running this case (3 attempts)"),
            ("c0002", "failed", "the worker pool kept breaking"),
            ("c0003", "failed", "RuntimeError: boom"), ("c0004", "crashed", "vehicle lost")]
    log.write_text("".join(json.dumps({"case": c, "row": {"status": st, "error": e}}) + "\n"
                           for c, st, e in rows) + '{"case": "c0005", "ro')
    assert sorted(read_progress(log)) == ["c0003", "c0004"]


def test_cli_bad_spec_exits_2_with_one_line(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("base: x.json\nseed: oops\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert err[0].startswith("quadfdi sweep: error: ") and "seed = 'oops'" in err[0]
    assert main(["sweep", str(tmp_path / "none.json")]) == 2
    assert "an existing sweep spec file" in capsys.readouterr().err


def test_summary_row_false_alarm_times():
    s = {"status": "completed", "stop_time": 10.0, "fault": {"onset": 5.0, "rotor": 2,
                                                             "severity": 1.0},
         "detection": {"time": 5.02, "delay": 0.02, "rotor": 3},
         "alarms": [[1.0, 1.5], [4.5, None]],
         "tracking": {"rms": 0.1, "max": 1.0, "final": 0.01, "max_after_fault": 1.0},
         "spin_rate": {"final": 40.0, "mean_last_2s": 40.5}}
    row = summary_row(s)
    assert row["false_alarm_time"] == 1.0 and row["alarm_time_after_fault"] == 5.0
    assert row["detected"] == 1 and row["isolation_correct"] == 0 and row["n_alarms"] == 2
    assert row["spin_rate"] == 40.5
    free = summary_row({**s, "fault": None, "detection": None})
    assert free["false_alarm_time"] == 6.0 and free["alarm_time_after_fault"] is None
    assert free["detected"] is None
    assert set(row) == set(SUMMARY_COLUMNS)


def test_report_tradeoff_and_summary():
    rows = [{"case": f"c{i}", "status": "completed", "fault.rotor": 2 if i % 2 else None,
             "fault.time": 1.0 if i % 2 else None, "fault.loe": 1.0 if i % 2 else None,
             "detector.threshold1": th, "detected": (i % 4 == 1) if i % 2 else None,
             "detection_delay": 0.02 if i % 4 == 1 else None,
             "false_alarm_time": 0.5 if (th > 0.5 and i % 2 == 0) else 0.0}
            for i, th in enumerate([0.3, 0.3, 0.3, 0.3, 0.7, 0.7, 0.7, 0.7])]
    rows[4]["status"] = "crashed"
    assert tradeoff(rows, "detector.threshold1") == [(0.3, 0.5, 0.0, 0.0, 4),
                                                     (0.7, 0.5, 0.5, 0.25, 4)]
    text = format_summary(rows, "t")
    assert "faulty flights 4: detected 2 (50 %)" in text
    assert "trade-off detector.threshold1 (detection / false alarms / lost before a fault): " \
        "0.3: 50 % / 0 % / 0 %; 0.7: 50 % / 50 % / 25 %" in text


def test_rate_interval_is_clopper_pearson():
    # closed forms: 0 of n -> [0, 1 - (a/2)^(1/n)]; n of n -> [(a/2)^(1/n), 1]
    lo, hi = rate_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** 0.1, rel=1e-9)
    lo, hi = rate_interval(20, 20)
    assert lo == pytest.approx(0.025 ** (1 / 20), rel=1e-9) and hi == 1.0
    lo, hi = rate_interval(5, 10)
    assert lo == pytest.approx(0.187086, abs=1e-6) and hi == pytest.approx(0.812914, abs=1e-6)
    assert rate_interval(0, 0) is None


def _noise_rows():
    rows = []
    for block, lat in (("a", 0), ("b", 10)):
        for scale in (1.0, 4.0):
            for k in range(4):
                faulty_case = k < 2
                noisy = scale > 1 and block == "a"
                rows.append({
                    "case": f"{block}{scale}{k}", "block": block, "status": "completed",
                    "sensors.scale": scale, "sensors.latency": lat,
                    "detector.measurement_delay": lat + 1,
                    "fault.rotor": 2 if faulty_case else None,
                    "fault.time": 5.0 if faulty_case else None,
                    "fault.loe": 1.0 if faulty_case else 0.0,
                    "detected": int(faulty_case and not (noisy and k == 1)) if faulty_case
                    else None,
                    "isolation_correct": 1 if faulty_case else None,
                    "detection_delay": (0.030 + 0.01 * k + lat / 1e3) if faulty_case else None,
                    "false_alarm_time": 0.2 if noisy and k == 3 else 0.0})
    rows[-1]["status"] = "failed"
    return rows


def test_study_against_a_varied_parameter(tmp_path):
    rows = _noise_rows()
    # detector parameters have the threshold trade-off of their own, fault.* and gust.* are the
    # faults themselves, and a value each block fixes (the latency) is the block's condition
    assert varied_factors(rows) == ["sensors.scale"]
    assert varied_factors(rows, prefix="detector.") == []
    table = study(rows, "sensors.scale")
    assert [(e["block"], e["value"]) for e in table] == [("a", 1.0), ("a", 4.0), ("b", 1.0),
                                                         ("b", 4.0)]
    a4 = table[1]
    assert (a4["flights"], a4["false_alarms"], a4["fa_flights"]) == (4, 1, 4)
    assert (a4["faulty"], a4["detected"], a4["right_rotor"]) == (2, 1, 1)
    assert a4["delay_median"] == pytest.approx(30.0)
    assert a4["fa_interval"] == rate_interval(1, 4)
    b4 = table[3]
    assert b4["flights"] == 3 and b4["skipped"] == 1 and b4["false_alarms"] == 0
    assert b4["delay_max"] == pytest.approx(50.0) and b4["delay_p90"] == pytest.approx(49.0)
    text = format_summary(rows, "t")
    assert "against sensors.scale:" in text and "against sensors.latency:" not in text
    assert "(1 failed or pending)" in text and "trade-off" not in text
    files, _ = write_report(rows, tmp_path, title="t")
    assert tmp_path / "factor_sensors_scale.png" in files
    assert (tmp_path / "factor_sensors_scale.png").stat().st_size > 10_000
    assert not (tmp_path / "factor_sensors_latency.png").exists()


def test_progress_bar_only_on_a_terminal():
    import io

    from quadfdi.orchestrator.campaign.campaign import CaseProgress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    bar = CaseProgress(4, 1, True, s)
    bar.update({"status": "completed"})
    bar.close()
    assert "2/4 cases" in s.getvalue() and s.getvalue().endswith("\n")
    s = Tty()
    CaseProgress(4, 0, False, s).update({"status": "failed"})  # --quiet
    assert s.getvalue() == ""
    s = io.StringIO()  # not a terminal
    CaseProgress(4, 0, True, s).update({"status": "completed"})
    assert s.getvalue() == ""
