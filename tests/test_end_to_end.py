"""The whole pipeline on the project's own system (ssp/): plant, controller, detector,
trajectory, wind, a rotor loss, results and plots. Short (0.5 s of flight); the full 20 s
scenarios are the closed-loop tests' job."""
from __future__ import annotations

import json

import pytest

from quadfdi.orchestrator.run import run_scenario


def test_short_rotor_loss_on_the_default_system(tmp_path):
    path = tmp_path / "short.json"  # no "system": the project's ssp/ folder
    path.write_text(json.dumps({
        "description": "rotor 2 lost at 0.2 s", "end": 0.5, "stepSize": 0.001,
        "defaults": {"model": "plant", "action": "override"},
        "events": [{"time": 0.2, "variable": "alpha[2]", "value": 1.0}]}))
    out = tmp_path / "out"
    s = run_scenario(path, out=out, quiet=True)
    assert s["status"] == "completed" and s["steps"] == 500
    assert s["detection"]["rotor"] == 2 and s["detection"]["delay"] <= 0.05
    assert s["fault"] == {"onset": 0.2, "rotor": 2, "severity": 1.0}
    assert set(s) >= {"status", "stop_time", "fault", "detection", "alarms", "tracking",
                      "spin_rate", "wall_time", "steps", "real_time_factor", "scenario",
                      "engine"}
    assert set(s["tracking"]) == {"rms", "max", "final", "max_after_fault"}
    assert s["tracking"]["rms"] is not None and s["tracking"]["max_after_fault"] is not None
    assert s["spin_rate"]["final"] is not None
    if s["detection"] is not None:
        assert s["detection"]["delay"] >= 0.0 and s["detection"]["rotor"] in (1, 2, 3, 4)
    files = {p.name for p in out.iterdir()}
    assert {"results.csv", "summary.json", "flight_path.png", "fault_flags.png",
            "residuals.png", "fault_estimates.png", "thrust_yaw.png"} <= files
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    for name in ("controller.thrust_cmd[1]", "detector.fault", "detector.residual[12]",
                 "plant.omega[3]", "trajectory.pos_ref[1]"):
        assert name in header


def test_same_inputs_give_bit_identical_results(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps({
        "end": 0.4, "stepSize": 0.001, "seed": 7,
        "parameters": {"wind.turbulence_force": 0.3},
        "events": [{"time": 0.1, "model": "plant", "variable": "alpha[3]", "action": "override",
                    "value": 1.0}]}))
    runs = []
    for i in range(2):
        run_scenario(path, out=tmp_path / f"out{i}", quiet=True, plots=False)
        runs.append((tmp_path / f"out{i}" / "results.csv").read_bytes())
    assert runs[0] == runs[1]
