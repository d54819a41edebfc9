"""The FMUs copied elsewhere and run by a Python that has never seen the project.

A fresh virtual environment gets fmpy and each FMU's ``resources/requirements.txt`` (what
``pythonfmu deploy`` installs) from the package index, nothing else; ``fmu_driver.py`` runs every
FMU there in one process and the outputs are compared with the components run here.
"""
from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import fmu_cases
from quadfdi.fmus.build import FMU_NAMES

pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.network]

HERE = Path(__file__).resolve().parent


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME", "PYTHONSTARTUP")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def test_fmus_run_in_a_fresh_environment_that_never_imported_the_project(fmus, tmp_path):
    work = tmp_path / "elsewhere"
    (work / "fmus").mkdir(parents=True)
    requirements = []
    for name in FMU_NAMES:
        copy = shutil.copy2(fmus[name], work / "fmus" / f"{name}.fmu")
        with zipfile.ZipFile(copy) as zf:
            req = work / f"{name}-requirements.txt"
            req.write_bytes(zf.read("resources/requirements.txt"))
            requirements += ["-r", str(req)]
    shutil.copy2(HERE / "fmu_driver.py", work / "fmu_driver.py")

    env = _clean_env()
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env,
                   cwd=work, timeout=300)
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    fmpy = f"fmpy=={importlib.metadata.version('fmpy')}"
    pip = subprocess.run([str(python), "-m", "pip", "install", "--quiet", fmpy, *requirements],
                         env=env, cwd=work, capture_output=True, text=True, timeout=900)
    assert pip.returncode == 0, pip.stderr[-3000:]

    job = {"runs": []}
    expected = []
    for name in FMU_NAMES:
        parameters, inputs = fmu_cases.case(name)
        job["runs"].append({"fmu": f"fmus/{name}.fmu", "parameters": parameters,
                            "inputs": inputs, "n_steps": fmu_cases.N_STEPS,
                            "dt": fmu_cases.DT})
        expected.append(fmu_cases.reference(name, parameters, inputs))
    (work / "job.json").write_text(json.dumps(job))
    proc = subprocess.run([str(python), "fmu_driver.py", "job.json", "result.json"], env=env,
                          cwd=work, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((work / "result.json").read_text())

    assert Path(result["python"]).parent == python.parent
    assert result["project_importable"] is False
    assert result["project_modules"] == []
    for name, got, want in zip(FMU_NAMES, result["runs"], expected):
        assert got == want, name
