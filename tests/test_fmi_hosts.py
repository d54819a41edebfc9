"""The FMUs in hosts that are not Python: a C host of our own and Ecos's C++ executable, each in a
process with an empty environment (no LD_PRELOAD, PYTHONHOME or PYTHONPATH), so the FMU's native
layer has to find, load and start a Python by itself (fmus/native/quadfdi_fmi2.c).

* ``tests/fmi_host.c``, compiled here, dlopens each FMU, sets its parameters, holds its inputs,
  steps 1 s and prints every output: bit for bit the component run in this process.
* The same host shows the statuses (fmi2Error for a bad parameter, then fmi2Reset works; for a
  step of size 0) and the override ``QUADFDI_LIBPYTHON``.
* Without a C compiler the FMUs keep pythonfmu's binary, with a warning; that binary is what
  fails in the C host.
* Ecos (``ecospy``'s standalone executable) runs ``quadfdi ssp``'s archive with a rotor loss:
  the same time series as our master to 1e-6 (Ecos writes 6 decimals and sums its clock in
  floating point), the same rotor isolated at the same step.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy import extract

import fmu_cases
from fmu_driver import run

from quadfdi.components import component_class
from quadfdi.fmus import native
from quadfdi.fmus.build import FMU_NAMES, build_fmus
from quadfdi.fmus.wrapper import class_name
from quadfdi.orchestrator.cli import main as quadfdi
from quadfdi.orchestrator.run import run_scenario

pytestmark = [pytest.mark.integration]

HERE = Path(__file__).resolve().parent
N_STEPS = 1000  # 1 s at 1 ms
K_HELD = 200    # the inputs of fmu_cases at this step, held constant


def _variables(folder: Path) -> tuple[str, dict[str, tuple[int, str]]]:
    root = ET.parse(folder / "modelDescription.xml").getroot()
    return root.get("guid"), {sv.get("name"): (int(sv.get("valueReference")), sv[0].tag[0])
                              for sv in root.iter("ScalarVariable")}


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    cc = native.compiler()
    assert cc, "the C host test needs a C compiler (cc, gcc or clang)"
    exe = tmp_path_factory.mktemp("host") / "fmi_host"
    subprocess.run([*cc.split(), "-O1", "-Wall", "-o", str(exe), str(HERE / "fmi_host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe


def _run_host(host: Path, folder: Path, name: str, tokens: list[str], n_steps: int = N_STEPS,
              env: dict | None = None):
    guid, _ = _variables(folder)
    return subprocess.run([str(host), str(folder), class_name(name), guid, str(n_steps),
                           repr(fmu_cases.DT), *tokens], env=env or {}, capture_output=True,
                          text=True, timeout=300)


def _held_case(name: str):
    """(parameters, inputs held at their values of step K_HELD, as N_STEPS-long series)."""
    parameters, inputs = fmu_cases.case(name)
    return parameters, {n: [v[K_HELD]] * N_STEPS for n, v in inputs.items()}


def _tokens(folder: Path, name: str, parameters: dict, inputs: dict) -> tuple[list[str], list]:
    _, variables = _variables(folder)
    outputs = [v.name for v in component_class(name).OUTPUTS]
    tokens = [f"p{variables[n][1]}{variables[n][0]}={v!r}" for n, v in parameters.items()]
    tokens += [f"u{variables[n][1]}{variables[n][0]}={v[0]!r}" for n, v in inputs.items()]
    tokens += [f"y{variables[n][1]}{variables[n][0]}" for n in outputs]
    return tokens, outputs


def _series(stdout: str, outputs: list[str]) -> dict[str, list]:
    rows = [line.split()[1:] for line in stdout.splitlines() if line.startswith("y")]
    cols = list(zip(*rows))
    return {n: [int(v) if "." not in v and "e" not in v and "n" not in v else float(v)
                for v in col] for n, col in zip(outputs, cols)}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_a_c_host_with_an_empty_environment_runs_each_fmu_bit_for_bit(host, unzipped, name):
    parameters, inputs = _held_case(name)
    tokens, outputs = _tokens(unzipped[name], name, parameters, inputs)
    proc = _run_host(host, unzipped[name], name, tokens)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = _series(proc.stdout, outputs)
    want = fmu_cases.reference(name, parameters, inputs, N_STEPS)
    assert len(got[outputs[0]]) == N_STEPS + 1
    assert {n: [float(v) for v in s] for n, s in got.items()} == \
        {n: [float(v) for v in s] for n, s in want.items()}
    assert any(len(set(s)) > 1 for s in want.values())  # something moved in that second


def test_the_c_host_gets_fmi2_error_and_can_reset(host, unzipped):
    """A bad parameter: fmi2Error (FMI 2.0: the instance may be reset), then fmi2Reset and a
    good run; a step of size 0: fmi2Error, nothing advanced."""
    parameters, inputs = _held_case("plant")
    tokens, outputs = _tokens(unzipped["plant"], "plant", parameters, inputs)
    _, variables = _variables(unzipped["plant"])
    proc = _run_host(host, unzipped["plant"], "plant",
                     [f"bR{variables['m_body'][0]}=-1.0", "zerostep", *tokens], n_steps=20)
    assert proc.returncode == 0, proc.stderr[-3000:]
    status = dict(line.split()[1:] for line in proc.stdout.splitlines()
                  if line.startswith("status"))
    assert status == {"fmi2ExitInitializationMode": "3", "fmi2Reset": "0",
                      "fmi2DoStep(h=0)": "3"}
    assert "parameter plant.m_body = -1.0 is not allowed: within (0, inf]" in proc.stderr
    assert "communication step size = 0.0 is not allowed" in proc.stderr
    want = fmu_cases.reference("plant", parameters, {n: v[:20] for n, v in inputs.items()}, 20)
    assert _series(proc.stdout, outputs) == want


def test_quadfdi_libpython_chooses_the_python(host, unzipped, tmp_path):
    """The variable wins over the build's record: a link to this Python's library (its home
    found from the library's real location) runs; a missing library is one clear message."""
    parameters, inputs = _held_case("wind")
    tokens, outputs = _tokens(unzipped["wind"], "wind", parameters, inputs)
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    assert lib.is_file(), "this Python has no shared library"
    link = tmp_path / "libpython-link.so"
    link.symlink_to(lib)
    proc = _run_host(host, unzipped["wind"], "wind", tokens, 50,
                     env={"QUADFDI_LIBPYTHON": str(link)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _series(proc.stdout, outputs) == fmu_cases.reference(
        "wind", parameters, {n: v[:50] for n, v in inputs.items()}, 50)
    missing = tmp_path / "no-such-libpython.so"
    proc = _run_host(host, unzipped["wind"], "wind", tokens, 50,
                     env={"QUADFDI_LIBPYTHON": str(missing)})
    assert proc.returncode == 3
    assert f"QUADFDI_LIBPYTHON={missing} cannot be loaded" in proc.stderr


def test_in_a_python_host_the_fmu_uses_the_hosts_interpreter(unzipped):
    """fmpy in this process: no second libpython is loaded, the outputs are the component's."""
    parameters, inputs = fmu_cases.case("plant")
    assert run(unzipped["plant"], parameters, inputs, 20, fmu_cases.DT) == \
        fmu_cases.reference("plant", parameters, inputs, 20)
    maps = Path("/proc/self/maps").read_text().splitlines()
    libs = {line.split()[-1] for line in maps if "/libpython3" in line}
    assert len({os.path.realpath(p) for p in libs}) <= 1, libs


def test_without_a_c_compiler_the_fmus_keep_pythonfmus_binary(host, tmp_path, monkeypatch,
                                                                capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    [fmu] = build_fmus(tmp_path / "fmus", ["wind"])
    assert native.NO_COMPILER in capsys.readouterr().err
    import pythonfmu
    original = Path(pythonfmu.__file__).parent / "resources/binaries/linux64/libpythonfmu-export.so"
    with zipfile.ZipFile(fmu) as zf:
        assert zf.read("binaries/linux64/QuadfdiWind.so") == original.read_bytes()
        assert "binaries/linux64/libpythonfmu-export.so" not in zf.namelist()
        assert json.loads(zf.read("resources/quadfdi_fmu.json"))["native"] == "pythonfmu"
    folder = Path(extract(str(fmu), unzipdir=str(tmp_path / "wind")))
    proc = _run_host(host, folder, "wind", [], 1)
    assert proc.returncode == 3 and "undefined symbol" in proc.stderr


# --- Ecos --------------------------------------------------------------------------------------
ECOS_END = 1.0
FAULT = 0.5  # rotor 2 lost
COMPARED = {"plant": ["eta", "pos", "eta_dot", "vel", "thrust"], "controller": ["thrust_cmd"],
            "detector": ["residual", "alpha_hat"]}


def _ecos_paths(work: Path) -> tuple[Path, Path]:
    """A runnable copy of the ``ecos`` executable (the wheel installs it without the execute
    bit) and the folder of ``libtbb.so.12`` (from the tbb package). Not imported: importing
    ecospy needs libtbb on the library path already."""
    spec = importlib.util.find_spec("ecospy")
    assert spec is not None, "ecospy is a test dependency (pip install -e '.[test]')"
    exe = work / "ecos"
    shutil.copy2(Path(spec.origin).parent / "binaries" / "ecos", exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    tbb = [f for f in importlib.metadata.files("tbb") if f.name == "libtbb.so.12"]
    assert tbb, "the tbb package has no libtbb.so.12"
    return exe, Path(tbb[0].locate()).resolve().parent


def _ecos_outputs(names: dict[str, list[str]]) -> list[tuple[str, str]]:
    out = []
    for comp, bases in names.items():
        for v in component_class(comp).OUTPUTS:
            if v.name.split("[")[0] in bases:
                out.append((comp, v.name))
    return out + [("detector", "fault"), ("detector", "rotor")]


def test_ecos_runs_the_ssp_like_our_master(fmu_dir, tmp_path):
    ssp = tmp_path / "quadfdi.ssp"
    assert quadfdi(["ssp", "--fmu-dir", str(fmu_dir), "--out", str(ssp)]) == 0
    exe, tbb = _ecos_paths(tmp_path)
    compared = _ecos_outputs(COMPARED)
    (tmp_path / "csv.xml").write_text(
        '<ecos:CsvConfig xmlns:ecos="https://github.com/Ecos-platform/ecos" '
        'decimationFactor="1"><ecos:components>' + "".join(
            f'<ecos:component name="{c}">' + "".join(
                f'<ecos:variable name="{v}"/>' for cc, v in compared if cc == c)
            + "</ecos:component>" for c in COMPARED) + "</ecos:components></ecos:CsvConfig>")
    # applied before the step that starts at FAULT, like our master's event (eps: Ecos's clock
    # is a running sum of the step)
    (tmp_path / "fault.xml").write_text(
        '<ecos:Scenario xmlns:ecos="https://github.com/Ecos-platform/ecos">'
        f'<action t="{FAULT}" eps="0.0005"><variable id="plant::alpha[2]">'
        '<ecos:real value="1.0"/></variable></action></ecos:Scenario>')
    proc = subprocess.run([str(exe), "simulate", "--path", ssp.name, "--stepSize", "0.001",
                           "--stopTime", str(ECOS_END), "--noParallel", "--csvConfig", "csv.xml",
                           "--scenarioConfig", "fault.xml", "-l", "info"],
                          cwd=tmp_path, env={"LD_LIBRARY_PATH": str(tbb)}, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    lines = (tmp_path / "quadfdi.csv").read_text().splitlines()
    header = lines[0].split(", ")
    ecos = [dict(zip(header, line.split(", "))) for line in lines[1:]]

    scenario = tmp_path / "fault.json"
    scenario.write_text(json.dumps({"end": ECOS_END, "stepSize": 0.001, "events": [
        {"time": FAULT, "model": "plant", "variable": "alpha[2]", "action": "override",
         "value": 1.0}]}))
    rep = run_scenario(scenario, engine="cosim", out=tmp_path / "ours", quiet=True,
                       plots=False, fmu_dir=fmu_dir)
    assert rep["status"] == "completed"
    ours_lines = (tmp_path / "ours" / "results.csv").read_text().splitlines()
    names = ours_lines[0].split(",")
    ours = [dict(zip(names, map(float, line.split(",")))) for line in ours_lines[1:]]

    # Ecos stops one step short of its stop time (its clock sums 0.001): compare what both have
    n = min(len(ecos), len(ours))
    assert n >= int(ECOS_END / 0.001)
    worst = 0.0
    for k in range(n):
        assert float(ecos[k]["time"]) == pytest.approx(ours[k]["time"], abs=1e-9)
        for comp, var in compared:
            kind = "INT" if var in ("fault", "rotor") else "REAL"
            a, b = float(ecos[k][f"{comp}::{var}[{kind}]"]), ours[k][f"{comp}.{var}"]
            worst = max(worst, abs(a - b))
            assert abs(a - b) <= 1e-6, (k, comp, var, a, b)
    assert worst > 0.0  # Ecos's 6 decimals: equality would mean nothing was compared

    def isolated(rows, key):
        return next(k for k, r in enumerate(rows) if float(r[key]) != 0.0)

    k_ecos = isolated(ecos, "detector::rotor[INT]")
    assert k_ecos == isolated(ours, "detector.rotor")
    assert float(ecos[k_ecos]["detector::rotor[INT]"]) == 2
    assert FAULT < ours[k_ecos]["time"] < FAULT + 0.1
