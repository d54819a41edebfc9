"""``pip install .`` (a wheel, not editable) into a fresh virtual environment, then ``quadfdi run``
of a shipped scenario and ``quadfdi sweep`` of the small example from an unrelated working
directory: nothing may depend on the checkout (its paths, its ssp/ folder, its build/ folder).

The fresh environment gets the project's dependencies from this environment's site-packages
(a ``.pth`` line: its own ``.pth`` files, among them the editable install's finder, are not run),
so the test needs no package index; ``pip check`` confirms that what the wheel declares is met.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from quadfdi.components import component_names

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.integration]


def _run(cmd, **kw):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout[-3000:]}\n" \
                                 f"{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("packaging")
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
          "--wheel-dir", str(tmp / "wheel"), str(ROOT)])
    wheel = next((tmp / "wheel").glob("quadfdi-*.whl"))
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    python = venv / "bin" / "python"
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                    "['purelib'])"]).stdout.strip()
    (Path(purelib) / "_deps_from_test_env.pth").write_text(sysconfig.get_paths()["purelib"]
                                                           + "\n")
    _run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", str(wheel)])
    work = tmp / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("QUADFDI_FMU_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(tmp / "cache")
    return venv, work, env, tmp


def test_the_wheel_installs_its_code_and_data_and_nothing_points_at_the_checkout(installed):
    venv, work, env, _ = installed
    out = _run([str(venv / "bin" / "python"), "-c", "import json, quadfdi.components, "
                "quadfdi.components.compiled as c, quadfdi.orchestrator.paths as p; "
                "print(json.dumps([quadfdi.components.__file__, str(p.SYSTEM_DIR), "
                "p.shipped(p.SCENARIO_DIR), c.NATIVE and c.GAUSS_AGREES]))"], cwd=work, env=env)
    module, system, scenarios, native = json.loads(out.stdout)
    assert Path(module).is_relative_to(venv) and Path(system).is_relative_to(venv)
    assert native  # the wheel carries the components' compiled twins (components/_native.c)
    assert (Path(system) / "SystemStructure.ssd").is_file()
    assert "square_rotor2_loss" in scenarios
    _run([str(venv / "bin" / "python"), "-m", "pip", "check"], cwd=work, env=env)


def test_run_a_shipped_scenario_from_an_unrelated_folder(installed):
    venv, work, env, tmp = installed
    _run([str(venv / "bin" / "quadfdi"), "run", "square_rotor2_loss", "--quiet", "--no-plots"],
         cwd=work, env=env)
    s = json.loads((work / "results" / "square_rotor2_loss" / "summary.json").read_text())
    assert s["status"] == "completed" and s["engine"] == "cosim"
    assert s["detection"]["rotor"] == 2
    # the FMUs were built into the user's cache, not into the installed package
    assert sorted(p.name for p in (tmp / "cache" / "quadfdi" / "fmus").glob("*.fmu")) == \
        sorted(f"{n}.fmu" for n in component_names())
    # with their native layer: its C source is package data
    with zipfile.ZipFile(tmp / "cache" / "quadfdi" / "fmus" / "plant.fmu") as zf:
        assert "binaries/linux64/libpythonfmu-export.so" in zf.namelist()


def test_sweep_the_small_example_from_an_unrelated_folder(installed):
    venv, work, env, _ = installed
    _run([str(venv / "bin" / "quadfdi"), "sweep", "small", "--workers", "2", "--quiet"],
         cwd=work, env=env)
    lines = (work / "results" / "small" / "results.csv").read_text().splitlines()
    assert len(lines) == 1 + 12
    assert (work / "results" / "small" / "summary.txt").is_file()
