"""``quadfdi run`` and ``quadfdi check``: exit codes 0 completed, 1 failed, 2 bad input or engine
not available, 3 crashed; results written where asked. Uses the open-loop system (plant,
trajectory, wind) so it runs before and without the controller."""
from __future__ import annotations

import json

import pytest

from mocks import OPEN_LOOP, write_scenario
from quadfdi.components.plant import HUMMINGBIRD
from quadfdi.components.wind import Wind
from quadfdi.orchestrator.cli import main

HOVER = HUMMINGBIRD.hover_thrust


def _hover(tmp_path, end=0.2, events=()):
    thrust = [{"time": 0.0, "model": "plant", "variable": f"thrust_cmd[{i}]",
               "action": "override", "value": HOVER} for i in range(1, 5)]
    return write_scenario(tmp_path, "hover.json", system=str(OPEN_LOOP), end=end,
                          stepSize=0.001, events=thrust + list(events))


def test_completed_run_exits_0_and_writes_results(tmp_path, capsys):
    fault = {"time": 0.1, "model": "plant", "variable": "alpha[2]", "action": "override",
             "value": 0.3}
    out = tmp_path / "out"
    assert main(["run", str(_hover(tmp_path, events=[fault])), "--out", str(out),
                 "--engine", "inprocess"]) == 0
    printed = capsys.readouterr().out
    assert "completed" in printed and "rotor 2 at alpha = 0.3 from 0.1 s" in printed
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["steps"] == 200 and s["stop_time"] == 0.2
    assert s["fault"] == {"onset": 0.1, "rotor": 2, "severity": 0.3}
    assert s["detection"] is None and s["alarms"] == []  # no detector in this system
    assert s["tracking"]["final"] < 0.05 and s["tracking"]["max_after_fault"] is not None
    assert s["engine"] == "inprocess" and s["real_time_factor"] > 0
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time", "plant.eta[1]", "plant.eta[2]"]
    assert "trajectory.waypoint" in header and "wind.wind_force[1]" in header
    assert {"flight_path.png", "thrust_yaw.png"} <= {p.name for p in out.iterdir()}
    assert not (out / "fault_flags.png").exists()  # no detector: that plot is skipped


def test_quiet_output_interval_and_no_plots(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(_hover(tmp_path)), "--out", str(out), "--quiet",
                 "--output-interval", "50", "--no-plots"]) == 0
    assert capsys.readouterr().out == ""
    rows = (out / "results.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "0.05", "0.1", "0.15", "0.2"]
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "summary.json"]


def test_falling_vehicle_exits_3(tmp_path, capsys):
    path = write_scenario(tmp_path, "fall.json", system=str(OPEN_LOOP), end=2.0, stepSize=0.001)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "crashed" and "below ground" in s["reason"]
    assert 0.5 < s["stop_time"] < 1.0  # free fall from 2 m: about 0.64 s plus the motor lag
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + s["steps"] + 1  # kept up to the crash


def test_failing_component_exits_1(tmp_path, capsys, monkeypatch):
    def broken(self, t, dt):
        if t >= 0.05:
            raise FloatingPointError("wind tunnel on fire")

    monkeypatch.setattr(Wind, "step", broken)
    out = tmp_path / "out"
    assert main(["run", str(_hover(tmp_path)), "--out", str(out), "--quiet",
                 "--engine", "inprocess"]) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed"
    assert "'wind'" in s["error"] and "t = 0.05" in s["error"] and "on fire" in s["error"]


@pytest.mark.integration
def test_cosim_engine_builds_missing_fmus_and_runs_them(tmp_path, capsys):
    fmus = tmp_path / "fmus"
    assert main(["run", str(_hover(tmp_path)), "--engine", "cosim", "--out", str(tmp_path),
                 "--quiet", "--no-plots", "--fmu-dir", str(fmus)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["engine"] == "cosim" and summary["status"] == "completed"
    # built on demand: the open-loop system's three, none of the others
    assert sorted(p.name for p in fmus.glob("*.fmu")) == ["plant.fmu", "trajectory.fmu",
                                                          "wind.fmu"]


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main([]) == 2
    with pytest.raises(SystemExit) as e:
        main(["run", str(_hover(tmp_path)), "--engine", "warp"])
    assert e.value.code == 2
    assert main(["run", str(_hover(tmp_path)), "--output-interval", "0"]) == 2


def test_an_output_folder_that_cannot_be_used_exits_2(tmp_path, capsys):
    """--out naming a file, and a folder where results.csv cannot be created: one line with
    the folder and the OS error, exit 2, before the run steps."""
    blocker = tmp_path / "taken"
    blocker.write_text("a file")
    assert main(["run", str(_hover(tmp_path)), "--out", str(blocker), "--engine", "inprocess",
                 "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"{blocker}: cannot create the output folder: [Errno 17]" in err
    assert "Traceback" not in err
    out = tmp_path / "out"
    (out / "results.csv").mkdir(parents=True)  # a folder where the file should go
    assert main(["run", str(_hover(tmp_path)), "--out", str(out), "--engine", "inprocess",
                 "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert f"{out}: cannot write results.csv: " in err and "Traceback" not in err
    assert not (out / "summary.json").exists()


def test_check_accepts_good_and_refuses_bad(tmp_path, capsys):
    assert main(["check", str(_hover(tmp_path))]) == 0
    assert "ok (200 steps" in capsys.readouterr().out
    bad = write_scenario(tmp_path, "bad.json", system=str(OPEN_LOOP), end=1.0,
                         events=[{"time": 2.0, "model": "plant", "variable": "alpha[1]",
                                  "action": "override", "value": 1}])
    assert main(["check", str(bad)]) == 2
    assert "events[0].time = 2.0" in capsys.readouterr().err


def test_default_out_folder_is_results_scenario_stem(tmp_path, monkeypatch, capsys):
    path = _hover(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(path), "--quiet", "--no-plots"]) == 0
    assert (tmp_path / "results" / "hover" / "summary.json").is_file()


def test_the_executable_is_main_then_its_objects_frozen_out_of_the_collector(tmp_path):
    """``quadfdi`` (the console script) returns main's exit code and, before the interpreter's
    exit, has every object frozen out of the garbage collector; main alone leaves it be."""
    import subprocess
    import sys

    scenario = _hover(tmp_path)
    probe = ("import gc, sys\n"
             "from quadfdi.orchestrator.cli import console, main\n"
             f"assert main(['check', {str(scenario)!r}]) == 0 and gc.get_freeze_count() == 0\n"
             "sys.argv = ['quadfdi', 'check', sys.argv[1]]\n"
             "code = console()\n"
             "print(code, gc.get_freeze_count() > 0)\n")
    done = subprocess.run([sys.executable, "-c", probe, str(tmp_path / "missing.json")],
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.splitlines()[-1].split() == ["2", "True"], done.stderr
