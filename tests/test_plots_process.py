"""The plots drawn by a helper process (:mod:`quadfdi.orchestrator.plot_process`), on the
figures it built while the run stepped: the same files, byte for byte, as drawn in the run's own
process; when the helper cannot start, dies (at the layout or after) or fails, the run draws
them itself and says so, never leaving one out nor a process behind; a layout the helper cannot
build leaves the figures to its job."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

import quadfdi.orchestrator.plot_process as pp
from mocks import short_hover_loss
from quadfdi.orchestrator.plots import FIGURES
from quadfdi.orchestrator.run import run_scenario


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    """Rotor 2 lost at 0.5 s in hover, 1.5 s: every figure has something to show."""
    return short_hover_loss(tmp_path_factory.mktemp("plots_process"), end=1.5, onset=0.5)


def _children() -> set[int]:
    """Processes whose parent is this one (Linux /proc)."""
    me, out = os.getpid(), set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == me:
                out.add(int(entry.name))
    return out


@pytest.fixture(scope="module")
def drawn_here(scenario, tmp_path_factory) -> dict[str, bytes]:
    out = tmp_path_factory.mktemp("here")
    mp = pytest.MonkeyPatch()
    mp.setattr(pp, "worth_it", lambda: False)
    try:
        rep = run_scenario(scenario, engine="inprocess", out=out, quiet=True)
    finally:
        mp.undo()
    assert rep["files"][2:] == list(FIGURES)
    return {name: (out / name).read_bytes() for name in FIGURES}


def _the_helper_draws(scenario, drawn_here, out, capsys) -> None:
    """A run whose helper draws the plots: the bytes drawn in the run's own process, no word
    of drawing them there, no process left behind."""
    before = _children()
    rep = run_scenario(scenario, engine="inprocess", out=out, quiet=True)
    assert rep["files"] == ["results.csv", "summary.json", *FIGURES]
    for name in FIGURES:
        assert (out / name).read_bytes() == drawn_here[name], name
    assert "drawn in this process" not in capsys.readouterr().err  # the helper did it
    assert _children() <= before


@pytest.mark.parametrize("early", [False, True])
def test_the_helper_draws_the_same_bytes(scenario, drawn_here, tmp_path, capsys, monkeypatch,
                                         early):
    """Without the early drawing (two cores) and with it (three or more): the bytes drawn in
    the run's process, the recording sent as where it lies."""
    assert pp.worth_it(), "this machine has two cores and fork: the helper is used"
    monkeypatch.setattr(pp, "early_worth_it", lambda: early)
    sent = []
    real = pp.PlotProcess._send
    monkeypatch.setattr(pp.PlotProcess, "_send",
                        lambda self, m: sent.append(type(m[1]).__name__) or real(self, m))
    _the_helper_draws(scenario, drawn_here, tmp_path, capsys)
    # the layout, where the recording is at 3/4 of the run (the early drawing), and at its end
    assert sent == ["dict", *(["SharedColumns"] if early else []), "SharedColumns"]


@pytest.mark.parametrize("broken", ["cannot start", "dies at the layout", "dies", "raises",
                                    "hangs"])
def test_a_broken_helper_leaves_the_plots_to_the_run(scenario, drawn_here, tmp_path, capsys,
                                                     monkeypatch, broken):
    if broken == "cannot start":
        monkeypatch.setattr(sys, "executable", str(tmp_path / "no-such-python"))
    elif broken == "dies at the layout":  # gone before the job: the job cannot be sent
        real = pp.subprocess.Popen
        monkeypatch.setattr(pp.subprocess, "Popen", lambda cmd, **kw: real(
            [cmd[0], "-c", "import pickle, sys; pickle.load(sys.stdin.buffer); sys.exit(3)"],
            **kw))
    elif broken == "dies":
        real = pp.subprocess.Popen
        monkeypatch.setattr(pp.subprocess, "Popen", lambda cmd, **kw: real(
            [cmd[0], "-c", "import sys; sys.stdin.buffer.read(); sys.exit(3)"], **kw))
    elif broken == "raises":
        real = pp.subprocess.Popen
        monkeypatch.setattr(pp.subprocess, "Popen", lambda cmd, **kw: real(
            [cmd[0], "-c", "import pickle, sys; sys.stdin.buffer.read(); "
                           "sys.stdout.buffer.write(pickle.dumps(('error', 'boom')))"], **kw))
    else:
        monkeypatch.setattr(pp, "TIMEOUT", 1.0)
        real = pp.subprocess.Popen
        monkeypatch.setattr(pp.subprocess, "Popen", lambda cmd, **kw: real(
            [cmd[0], "-c", "import sys, time; sys.stdin.buffer.read(); time.sleep(60)"], **kw))
    before = _children()
    rep = run_scenario(scenario, engine="inprocess", out=tmp_path, quiet=True)
    assert rep["files"] == ["results.csv", "summary.json", *FIGURES]
    for name in FIGURES:
        assert (tmp_path / name).read_bytes() == drawn_here[name], name
    err = capsys.readouterr().err
    if broken not in ("cannot start", "dies at the layout"):
        assert "plots drawn in this process" in err
        assert {"dies": "exit 3", "raises": "boom", "hangs": "more than 1 s"}[broken] in err
    assert _children() <= before


def test_a_layout_the_helper_cannot_build_leaves_it_to_the_job(scenario, drawn_here, tmp_path,
                                                                capsys, monkeypatch):
    class BadLayout(pp.PlotProcess):
        def __init__(self, layout=None):
            super().__init__({"no such argument": 1})

    monkeypatch.setattr(pp, "PlotProcess", BadLayout)
    _the_helper_draws(scenario, drawn_here, tmp_path, capsys)  # it still draws


def test_a_run_without_plots_starts_no_helper(scenario, tmp_path, monkeypatch):
    started = []
    monkeypatch.setattr(pp, "PlotProcess", lambda: started.append(1))
    run_scenario(scenario, engine="inprocess", out=tmp_path, quiet=True, plots=False)
    run_scenario(scenario, engine="inprocess", quiet=True)
    assert not started and not list(tmp_path.glob("*.png"))


def test_a_failed_run_closes_its_helper(scenario, tmp_path, monkeypatch):
    from quadfdi.orchestrator.master import Master

    def boom(*a, **k):
        raise RuntimeError("the master broke")

    monkeypatch.setattr(Master, "run", boom)
    before = _children()
    with pytest.raises(RuntimeError, match="the master broke"):
        run_scenario(scenario, engine="inprocess", out=tmp_path, quiet=True)
    assert _children() <= before


def test_the_helper_reads_the_recording_where_the_run_wrote_it(monkeypatch, tmp_path):
    """A recorder on the memory of a PlotProcess is sent as where its columns lie (a few
    hundred bytes instead of the values) and read back as the same values and times; a
    recorder on its own memory, or one whose column shares a block with a String, is sent as
    the values."""
    import pickle

    import numpy as np

    from quadfdi.orchestrator.master import RunInfo, RunResult
    from quadfdi.orchestrator.observers import Recorder

    info = RunInfo(("a", "b"), (("x", "on"), ("y", "s")), (("Real", "Boolean"),
                                                           ("Real", "String")),
                   0.001, 2.0, 999)
    shared = pp.SharedMemory()
    try:
        rec = Recorder(allocate=shared.allocate)
        rec.start(info)
        for k in range(1000):
            rec.observe(k, 2.0 + k * 0.001, [[0.5 * k, k % 3 == 0], [-k, f"s{k}"]])
        rec.finish(RunResult("completed", 999, 0.1))
        assert rec.buffer is shared.memory
        assert pp.SharedColumns.possible(rec, ["a.x", "a.on"])
        assert not pp.SharedColumns.possible(rec, ["a.x", "b.y"])  # b.y sits beside b.s
        message = pickle.dumps(pp.SharedColumns(rec, shared.fd, ["a.x", "a.on"]))
        assert len(message) < 1000
        cols = pickle.loads(message)  # a mapping of its own, as in the helper
        assert cols.times == rec.times
        np.testing.assert_array_equal(cols.array("a.x"), rec.array("a.x"))
        assert cols.column("a.on") == rec.column("a.on")
        assert cols.array("b.y") is None
        assert shared.allocate(64) is None  # one recording per memory
    finally:
        shared.close()

    sent = []
    real = pp.PlotProcess._send
    monkeypatch.setattr(pp.PlotProcess, "_send",
                        lambda self, m: sent.append(type(m[1]).__name__) or real(self, m))
    helper = pp.PlotProcess()
    try:
        own = Recorder()
        own.start(info)
        own.observe(0, 2.0, [[0.0, True], [0.0, "s"]])
        helper.submit("write_signal_plots", own, tmp_path)
    finally:
        helper.close()
    assert sent == ["RecordedColumns"]


def test_the_helper_draws_the_part_under_the_data_while_the_run_steps(scenario, drawn_here,
                                                                        tmp_path, capsys,
                                                                        monkeypatch):
    """Given the time (the run held 3 s before asking, 2 s after), the helper draws the
    figures' part under the data from the recording so far and the rest after the run: the
    bytes drawn in the run's own process, at least the fault flags (fixed limits) drawn from
    their early image."""
    import time

    asked, drawn = [], []
    real_observe, real_result = pp.EarlyDrawing.observe, pp.PlotProcess.result

    def observe(self, k, t, outputs):
        if k == self._at:
            time.sleep(3.0)  # the helper has imported matplotlib and built its figures
            asked.append(k)
            real_observe(self, k, t, outputs)
            time.sleep(2.0)  # and draws them early before the run goes on
        return None

    def result(self, *a, **k):
        files = real_result(self, *a, **k)
        drawn.append(self.drawn_early)
        return files

    monkeypatch.setattr(pp, "early_worth_it", lambda: True)  # as with a third core
    monkeypatch.setattr(pp.EarlyDrawing, "observe", observe)
    monkeypatch.setattr(pp.PlotProcess, "result", result)
    _the_helper_draws(scenario, drawn_here, tmp_path, capsys)
    assert asked == [int(pp.EARLY_AT * 1500)] and drawn and drawn[0] >= 1


def test_an_early_drawing_that_fails_leaves_the_job_new_figures():
    """If drawing early fails half-way (here the recording cannot be read), the job gets no
    early images and figures of its own, not the ones the failure left data on."""
    from quadfdi.orchestrator import plots

    class Broken:
        times, names, types = [0.0, 0.001], ["plant.pos[1]"], ["Real"]

        def array(self, name):
            raise OSError("the shared memory is gone")

        column = array

    arguments = {"title": "t", "span": (0.0, 0.001)}
    layout = plots.Layout(**dict(arguments, only=pp.HALVES[0]))
    early, figures = pp._early(plots, ("early", Broken(), 0.001, {"title": "t"}), arguments,
                               layout, pp.HALVES[0])
    assert early is None and figures is not layout and set(figures.figures) == set(pp.HALVES[0])


def test_a_run_refused_before_it_steps_closes_its_helper(scenario, tmp_path):
    """The helper starts before the recorder: a recorder that refuses its arguments (here the
    output interval) leaves no process behind."""
    before = _children()
    with pytest.raises(ValueError, match="output_interval = 0"):
        run_scenario(scenario, engine="inprocess", out=tmp_path, quiet=True, output_interval=0)
    assert _children() <= before


def test_the_early_drawing_waits_for_a_third_core(monkeypatch):
    monkeypatch.setattr(pp.os, "cpu_count", lambda: 2)
    assert not pp.early_worth_it()
    monkeypatch.setattr(pp.os, "cpu_count", lambda: 3)
    assert pp.early_worth_it()
