"""Observers: the summary's figures (detection, alarms, tracking, spin), the stop condition,
the fault and gust intervals read from a scenario, and the CSV format."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from quadfdi.orchestrator.master import RunInfo, RunResult
from quadfdi.orchestrator.observers import (Recorder, Summary, VehicleLost, fault_intervals,
                                            fault_of, gust_intervals, write_csv)

PLANT = ("eta[1]", "eta[2]", "eta[3]", "pos[1]", "pos[2]", "pos[3]", "eta_dot[1]", "eta_dot[2]",
         "eta_dot[3]", "vel[1]", "vel[2]", "vel[3]", "omega[3]")
INFO = RunInfo(("plant", "trajectory", "detector"),
               (PLANT, ("pos_ref[1]", "pos_ref[2]", "pos_ref[3]"), ("fault", "rotor")),
               (("Real",) * 13, ("Real",) * 3, ("Integer",) * 2), 0.001, 0.0, 100)


def _outputs(k: int) -> list[list]:
    plant = [0.0] * 13
    plant[3] = 0.001 * k  # x drifts 1 mm per step from the reference at 0
    plant[5] = -2.0
    plant[12] = -0.5 * k  # yaw rate
    fault, rotor = 0, 0
    if 5 <= k < 8:
        fault = 1  # a false alarm before the fault
    if k >= 30:
        fault, rotor = 1, (0 if k < 35 else 2)
    return [plant, [0.0, 0.0, -2.0], [fault, rotor]]


def _ev(time, variable, value, action="override", model="plant", index=0):
    return SimpleNamespace(time=time, step=round(time / 0.001), index=index, model=model,
                           variable=variable, action=action, value=value)


def test_summary_detection_alarms_tracking_spin():
    s = Summary({"onset": 0.03, "rotor": 2, "severity": 1.0}, (0.0, 0.0, -2.0))
    s.start(INFO)
    for k in range(101):
        s.observe(k, k * 0.001, _outputs(k))
    s.finish(RunResult("completed", 100, 0.1))
    r = s.result
    assert r["detection"] == {"time": 0.035, "delay": 0.005, "rotor": 2}
    assert r["alarms"] == [[0.005, 0.008], [0.03, None]]
    err = [0.001 * k for k in range(101)]
    assert r["tracking"]["rms"] == pytest.approx(math.sqrt(sum(e * e for e in err) / 101))
    assert r["tracking"]["max"] == pytest.approx(0.1)
    assert r["tracking"]["final"] == pytest.approx(0.1)
    assert r["tracking"]["max_after_fault"] == pytest.approx(0.1)
    assert r["spin_rate"]["final"] == -50.0
    assert r["spin_rate"]["mean_last_2s"] == pytest.approx(-25.0)  # the whole 0.1 s run
    assert (r["status"], r["stop_time"], r["steps"]) == ("completed", 0.1, 100)


def test_summary_without_detector_or_fault():
    info = RunInfo(("plant",), (PLANT,), (("Real",) * 13,), 0.001, 0.0, 10)
    s = Summary(None, None)
    s.start(info)
    for k in range(11):
        s.observe(k, k * 0.001, _outputs(k)[:1])
    s.finish(RunResult("crashed", 10, 0.01, reason="below ground"))
    r = s.result
    assert r["status"] == "crashed" and r["reason"] == "below ground"
    assert r["fault"] is None and r["detection"] is None and r["alarms"] == []
    assert r["tracking"] == {"rms": None, "max": None, "final": None, "max_after_fault": None}


@pytest.mark.parametrize("change,reason", [
    ({0: 2.0}, "tilt"), ({0: 1.2, 1: 1.2}, None), ({5: 0.01}, "below ground"), ({9: math.nan}, "non-finite"),
    ({}, None), ({0: 1.2}, None)])
def test_vehicle_lost(change, reason):
    v = VehicleLost()
    v.start(INFO)
    outs = _outputs(0)
    for j, x in change.items():
        outs[0][j] = x
    got = v.observe(1, 0.001, outs)
    assert (got is None) if reason is None else (reason in got)


def test_fault_and_gust_intervals_from_events():
    events = [_ev(3.0, "alpha[2]", 0.6, index=0), _ev(5.0, "alpha[2]", 1.0, index=1),
              _ev(8.0, "alpha[2]", None, action="reset", index=2),
              _ev(1.0, "wind_force[1]", 2.0, index=3),
              _ev(2.0, "wind_force[1]", None, action="reset", index=4),
              _ev(1.0, "thrust_cmd[1]", 1.0, index=5)]
    assert fault_of(events) == {"onset": 3.0, "rotor": 2, "severity": 0.6}
    assert fault_of(events[3:]) is None
    assert fault_intervals(events, 20.0) == [(3.0, 5.0, 2, 0.6), (5.0, 8.0, 2, 1.0)]
    assert fault_intervals([_ev(3.0, "alpha[4]", 1.0)], 20.0) == [(3.0, 20.0, 4, 1.0)]
    wind = SimpleNamespace(gust_start=10.0, gust_duration=1.5, gust_force=(0, 3.0, 0),
                           gust_moment=(0, 0, 0))
    assert gust_intervals(wind, events, 20.0) == [(1.0, 2.0), (10.0, 11.5)]
    calm = SimpleNamespace(gust_start=10.0, gust_duration=1.5, gust_force=(0, 0, 0),
                           gust_moment=(0, 0, 0))
    assert gust_intervals(calm) == []


def test_csv_has_time_then_columns_and_integers(tmp_path):
    rec = Recorder(["plant.pos[1]", "detector.fault"], output_interval=10)
    rec.start(INFO)
    for k in range(101):
        rec.observe(k, k * 0.001, _outputs(k))
    rec.finish(RunResult("completed", 100, 0.1))
    lines = write_csv(rec, tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "time,plant.pos[1],detector.fault"
    assert lines[1] == "0,0,0"  # reals in their shortest exact text
    assert lines[4] == "0.03,0.03,1"
    assert len(lines) == 1 + 11
    with pytest.raises(KeyError, match="plant.nope"):
        Recorder(["plant.nope"]).start(INFO)


def test_csv_values_read_back_bit_for_bit(tmp_path):
    """Every recorded double reads back as the same bits; integers, booleans and strings keep
    their types; the String column is quoted, a quote inside doubled."""
    import csv
    import struct

    reals = [0.0, -0.0, 0.1 + 0.2, 1e-7, 5e-324, 1e22, -1.7976931348623157e308, math.pi,
             math.nan, math.inf, -math.inf, 3.0220000000000002]
    info = RunInfo(("a", "b"), (("x", "n"), ("on", "s")), (("Real", "Integer"),
                                                            ("Boolean", "String")),
                   0.001, 0.0, len(reals) - 1)
    rec = Recorder()
    rec.start(info)
    for k, x in enumerate(reals):
        rec.observe(k, k * 0.001, [[x, -k], [k % 2 == 1, f'say "{k}", ok']])
    rec.finish(RunResult("completed", len(reals) - 1, 0.011))
    with write_csv(rec, tmp_path / "r.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time", "a.x", "a.n", "b.on", "b.s"]
    bits = [struct.pack("<d", float(r[1])) for r in rows[1:]]
    assert bits == [struct.pack("<d", x) for x in reals]
    assert [int(r[2]) for r in rows[1:]] == [-k for k in range(len(reals))]
    assert [r[3] for r in rows[1:]] == ["0", "1"] * (len(reals) // 2)
    assert rows[4][4] == 'say "3", ok'
    assert 'say ""3"", ok' in (tmp_path / "r.csv").read_text()
    assert rec.column("a.n")[:3] == [0, -1, -2] and rec.column("b.on")[:2] == [False, True]
    assert math.copysign(1.0, rec.column("a.x")[1]) == -1.0


def _fed(observers, info, rows):
    """``rows`` (lists of per-slave outputs) through ``observers`` as a master would."""
    for ob in observers:
        ob.start(info)
    for k, outs in enumerate(rows):
        for ob in observers:
            ob.observe(k, k * info.step_size, outs)
    for ob in observers:
        ob.finish(RunResult("completed", len(rows) - 1, (len(rows) - 1) * info.step_size))


@pytest.mark.parametrize("chunk, interval", [(1, 1), (7, 1), (7, 3), (1000, 2)])
def test_csv_stream_writes_the_bytes_of_write_csv(tmp_path, chunk, interval):
    """results.csv written in chunks while the run goes is write_csv's file after it: reals,
    integers, booleans and a quoted String block, a run that ends between recorded steps
    (interval 3 over 50 steps), chunks of one row and a chunk larger than the run."""
    from quadfdi.orchestrator.observers import CsvStream

    info = RunInfo(("a", "b"), (("x", "n"), ("on", "s")), (("Real", "Integer"),
                                                            ("Boolean", "String")),
                   0.001, 0.25, 49)
    rows = [[[math.sin(k) * 10 ** (k % 9 - 4), -k], [k % 3 == 0, f'r "{k}", ok']]
            for k in range(50)]
    rec = Recorder(output_interval=interval)
    stream = CsvStream(rec, tmp_path / "stream.csv", chunk_rows=chunk)
    _fed([rec, stream], info, rows)
    stream.close()
    stream.close()  # again: nothing
    whole = write_csv(rec, tmp_path / "whole.csv").read_bytes()
    assert (tmp_path / "stream.csv").read_bytes() == whole
    assert whole.count(b"\n") == 1 + len(rec) and len(rec) == -(-49 // interval) + 1


def test_csv_stream_halves_its_last_chunks(tmp_path, monkeypatch):
    """The last 2 chunk_rows rows of the planned run go in halving chunks down to TAIL_ROWS:
    the chunk left to write after the last step is at most TAIL_ROWS rows; the same bytes."""
    from quadfdi.orchestrator.observers import CsvStream
    from quadfdi.orchestrator.observers import recorder as recorder_module

    sizes = []
    real = recorder_module.write_table
    monkeypatch.setattr(recorder_module, "write_table",
                        lambda table, sink: sizes.append(table.num_rows) or real(table, sink))
    monkeypatch.setattr(recorder_module, "TAIL_ROWS", 10)
    info = RunInfo(("a",), (("x",),), (("Real",),), 0.001, 0.0, 3000)
    rec = Recorder()
    stream = CsvStream(rec, tmp_path / "stream.csv", chunk_rows=1000)
    _fed([rec, stream], info, [[[0.5 * k]] for k in range(3001)])
    stream.close()
    assert sizes == [1000, 1000, 500, 250, 125, 63, 31, 16, 10, 6]
    assert (tmp_path / "stream.csv").read_bytes() == \
        write_csv(rec, tmp_path / "whole.csv").read_bytes()


def test_csv_stream_needs_its_recorder_first(tmp_path):
    from quadfdi.orchestrator.observers import CsvStream

    rec = Recorder()
    stream = CsvStream(rec, tmp_path / "r.csv")
    with pytest.raises(RuntimeError, match="Recorder must be started before it"):
        stream.start(INFO)
    with pytest.raises(ValueError, match="chunk_rows = 0 is not allowed"):
        CsvStream(rec, tmp_path / "r.csv", chunk_rows=0)


def test_csv_stream_says_which_folder_it_cannot_write(tmp_path, monkeypatch):
    """A folder that cannot be written is refused at the start; a chunk that fails (a full
    disk) is reported by close, with the folder, the file and the OS error."""
    import errno

    from quadfdi.orchestrator.errors import OutputFolderError
    from quadfdi.orchestrator.observers import CsvStream
    from quadfdi.orchestrator.observers import recorder as recorder_module

    rec = Recorder()
    stream = CsvStream(rec, tmp_path / "missing" / "r.csv")
    rec.start(INFO)
    with pytest.raises(OutputFolderError, match=r"missing: cannot write results.csv: "):
        stream.start(INFO)

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recorder_module, "write_table", full)
    stream = CsvStream(rec, tmp_path / "r.csv", chunk_rows=10)
    rows = [_outputs(k) for k in range(40)]
    _fed([rec, stream], INFO, rows)
    with pytest.raises(OutputFolderError, match=r"cannot write results.csv: \[Errno 28\] No "
                       "space left on device") as got:
        stream.close()
    assert got.value.errno == errno.ENOSPC


def test_recorder_names_an_output_that_is_no_number():
    rec = Recorder()
    rec.start(INFO)
    outs = _outputs(0)
    outs[1][2] = "high"
    with pytest.raises(TypeError, match=r"trajectory.pos_ref\[3\] = 'high' at step 0 is not "
                       "allowed: a number"):
        rec.observe(0, 0.0, outs)


def test_progress_bar_draws_and_ends_the_line():
    import io

    from quadfdi.orchestrator.master import RunInfo, RunResult
    from quadfdi.orchestrator.observers import Progress

    buf = io.StringIO()
    p = Progress(stream=buf, every=5)
    p.start(RunInfo(("a",), (("x",),), (("Real",),), 0.1, 0.0, 10))
    for k in range(1, 11):
        p.observe(k, k * 0.1, [[0.0]])
    p.finish(RunResult("completed", 10, 1.0))
    text = buf.getvalue()
    assert text.count("\r") == 4  # start, k = 5, k = 10, finish
    assert "100.0 %" in text and text.endswith("\n")


def test_no_progress_bar_when_not_a_terminal(tmp_path, capsys):
    from mocks import OPEN_LOOP, write_scenario
    from quadfdi.orchestrator.run import run_scenario

    path = write_scenario(tmp_path, "s.json", system=str(OPEN_LOOP), end=0.05, stepSize=0.001)
    run_scenario(path, quiet=False, plots=False)
    assert "[#" not in capsys.readouterr().err
