"""An FMU that fails during a run stops it cleanly: results up to then are written, the summary
says failed with the FMU, the time and its message, the exit code is 1, no instance is left."""
import csv
import json

import pytest

from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.run import build_master
from quadfdi.orchestrator.scenario import load_scenario

pytestmark = [pytest.mark.integration]

# alpha[2] driven past its range [0, 1] by a bias at 0.05 s (an override would be refused when
# the scenario is read; a bias adds to whatever the input has): the plant refuses the step
SCENARIO = {
    "description": "a bias drives alpha[2] out of range", "end": 0.2, "stepSize": 0.001,
    "defaults": {"model": "plant", "action": "bias"},
    "events": [{"time": 0.05, "variable": "alpha[2]", "value": 1.3}]}


@pytest.fixture()
def scenario(tmp_path):
    path = tmp_path / "bad_bias.json"
    path.write_text(json.dumps(SCENARIO))
    return path


@pytest.mark.parametrize("engine", ["cosim", "inprocess"])
def test_a_failing_component_stops_the_run_cleanly(scenario, tmp_path, engine, capsys):
    out = tmp_path / engine
    assert main(["run", str(scenario), "--engine", engine, "--out", str(out), "--quiet"]) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed"
    assert "plant" in s["error"] and "0.05" in s["error"]
    assert "alpha[2]" in s["error"] and "[0, 1]" in s["error"]
    with (out / "results.csv").open() as f:
        rows = list(csv.reader(f))
    assert float(rows[-1][0]) == pytest.approx(0.05)  # every step before the failure is kept
    assert len(rows) == 1 + 51


@pytest.mark.parametrize("cache", [True, False])
def test_no_fmu_instance_is_left_behind(scenario, monkeypatch, cache):
    """After a failed run every instance is freed; the FMUs unpacked for the run alone are
    removed, those in the cache of unpacked FMUs stay for the next run."""
    from pathlib import Path

    if not cache:
        monkeypatch.setenv("QUADFDI_FMU_CACHE", "0")
    sc = load_scenario(scenario)
    master = build_master(sc, engine="cosim")
    folders = [Path(s._unzip) for s in master.slaves]
    assert all(s._shared is cache for s in master.slaves)
    result = master.run(sc.n_steps, sc.events)
    assert result.status == "failed" and result.error.slave == "plant"
    assert all(s._fmu is None for s in master.slaves)
    assert all(f.exists() is cache for f in folders)
