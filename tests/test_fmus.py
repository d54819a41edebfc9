"""The five FMUs, built from the work tree once per session and run with fmpy in this process.

This process has imported ``quadfdi.components`` (the in-process references do): that the FMUs
still run their own copies is part of what is tested.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy.validation import validate_fmu

import fmu_cases
from fmu_driver import ERROR, OK, Fmu, run

from quadfdi.components import component_class
from quadfdi.components.params import param_meta, param_values
from quadfdi.fmus.build import FMU_NAMES, BuildError, build_fmus
from quadfdi.fmus.validate import validate_fmus
from quadfdi.components.units import UnitError, base_units

pytestmark = [pytest.mark.integration]

HERE = Path(__file__).resolve().parent


def _md(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


# --- build and validation ---------------------------------------------------------------------
def test_build_writes_one_fmu_per_component(fmus):
    assert list(fmus) == list(FMU_NAMES)
    for name, path in fmus.items():
        assert path.name == f"{name}.fmu"
        assert path.stat().st_size > 100_000  # two platform binaries and the Python sources


def test_build_rejects_an_unknown_name(tmp_path):
    with pytest.raises(BuildError, match="'rotor'.*known: plant, sensors, controller"):
        build_fmus(tmp_path, ["rotor"])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmpy_validation_finds_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name])) == []
    assert validate_fmus([fmus[name]]) == {fmus[name]: []}


def test_validation_reports_a_missing_file(tmp_path):
    missing = tmp_path / "none.fmu"
    assert validate_fmus([missing]) == {missing: [f"{missing} does not exist"]}


def test_units_are_written_as_si_base_units():
    assert base_units("N") == {"kg": 1, "m": 1, "s": -2}
    assert base_units("N/(rad/s)2") == {"kg": 1, "m": 1, "rad": -2}
    assert base_units("1/(N.s)") == {"kg": -1, "m": -1, "s": 1}
    assert base_units("kg.m2") == {"kg": 1, "m": 2}
    assert base_units("N.m.s/rad") == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert base_units("1") == {}
    with pytest.raises(UnitError, match="unknown symbol 'furlong'"):
        base_units("furlong/s")


@pytest.mark.parametrize("name", FMU_NAMES)
def test_model_description_follows_the_component(fmus, name):
    cls = component_class(name)
    root = _md(fmus[name])
    cosim = root.find("CoSimulation").attrib
    assert cosim["canHandleVariableCommunicationStepSize"] == "false"
    assert cosim["canGetAndSetFMUstate"] == "true" and cosim["canSerializeFMUstate"] == "true"
    assert root.find("DefaultExperiment").attrib == {"startTime": "0.0", "stopTime": "20.0",
                                                     "stepSize": "0.001"}
    units = {u.get("name"): {k: int(v) for k, v in u.find("BaseUnit").attrib.items()}
             for u in root.find("UnitDefinitions")}
    svs = {sv.get("name"): sv for sv in root.find("ModelVariables")}
    for v in cls.INPUTS + cls.OUTPUTS:
        sv = svs[v.name]
        assert sv[0].tag == v.type
        assert sv.get("description") == v.description
        assert sv[0].get("unit") == (v.unit or None)
        if v.unit:
            assert units[v.unit] == base_units(v.unit)
    for v in cls.INPUTS:
        assert svs[v.name].get("causality") == "input"
        assert svs[v.name][0].get("start") == repr(v.start)
    defaults = cls.default_params()
    meta = param_meta(defaults)
    for pname, value in param_values(defaults).items():
        sv = svs[pname]
        assert sv.get("causality") == "parameter"
        assert sv.get("variability") == ("tunable" if meta[pname]["tunable"] else "fixed")
        assert sv[0].tag == meta[pname]["type"]
        assert type(value)(sv[0].get("start")) == value  # exact, not 16 digits
    n_in = len(cls.INPUTS)
    outputs = [str(n_in + i + 1) for i in range(len(cls.OUTPUTS))]
    ms = root.find("ModelStructure")
    assert [u.get("index") for u in ms.find("Outputs")] == outputs
    assert all(u.get("dependencies") == "" for u in ms.find("Outputs"))
    assert [u.get("index") for u in ms.find("InitialUnknowns")] == outputs


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmu_carries_its_own_uniquely_named_code(fmus, name):
    with zipfile.ZipFile(fmus[name]) as zf:
        files = set(zf.namelist())
        names = json.loads(zf.read("resources/quadfdi_fmu.json"))
        assert zf.read("resources/slavemodule.txt").decode() == f"quadfdi_{name}"
        requirements = zf.read("resources/requirements.txt").decode()
    assert names["fmu_package"].startswith(f"quadfdi_fmu_{name}_")
    assert names["components"].startswith(f"quadfdi_components_{name}_")
    for f in ("__init__.py", "adapter.py", "pythonfmu07.py"):
        assert f"resources/{names['fmu_package']}/{f}" in files
    for p in (HERE.parent / "components").glob("*.py"):
        assert f"resources/{names['components']}/{p.name}" in files
    assert not any(f.startswith(("resources/components/", "resources/quadfdi/")) for f in files)
    # self-contained: the host's Python needs only its standard library (the controller needed
    # numpy for its mixer inverse until that became an exact pure-Python one)
    assert requirements.startswith("#") and len(requirements.splitlines()) == 1
    for f in ("__init__.py", "fmi2slave.py", "enums.py", "variables.py"):
        assert f"resources/pythonfmu/{f}" in files


# --- running ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmu_outputs_equal_the_component_in_process(unzipped, name):
    """Bit-identical: the same Python code on the same doubles; FMI passes doubles unchanged."""
    parameters, inputs = fmu_cases.case(name)
    got = run(unzipped[name], parameters, inputs, fmu_cases.N_STEPS, fmu_cases.DT)
    want = fmu_cases.reference(name, parameters, inputs)
    assert got == want
    # the case moves every output of the plant, trajectory and wind somewhere
    moved = [n for n, series in want.items() if len(set(series)) > 1]
    assert len(moved) >= len(want) // 3


def test_fmu_runs_its_own_copy_not_the_hosts(unzipped):
    run(unzipped["plant"], {}, {}, 1, fmu_cases.DT)
    assert "quadfdi.components.plant" in sys.modules  # the host's copy is loaded here ...
    cls = sys.modules["quadfdi_plant"].QuadfdiPlant
    package = sys.modules[cls.components_package]
    # ... and the FMU's is its own, from the resources of an unzipped plant FMU (this test's, or
    # that of an earlier test of this session: a module is imported once per process)
    assert cls.components_package.startswith("quadfdi_components_plant_")
    assert Path(package.__file__).parent.parent.name == "resources"
    assert sys.modules[f"{cls.components_package}.plant"].Plant is not \
        sys.modules["quadfdi.components.plant"].Plant


def test_the_fmus_step_with_the_compiled_twins_they_ship(fmus, unzipped):
    """Where the installation built the components' compiled twins, every FMU ships them in
    its components copy, and an FMU's own copy steps with them (the same doubles as its
    Python: tests/test_native.py), without anything from the host's package."""
    from quadfdi.components import compiled

    if compiled.twins is None:
        pytest.skip("the package was built without its compiled twins (no C compiler)")
    for name in FMU_NAMES:
        with zipfile.ZipFile(fmus[name]) as zf:
            package = json.loads(zf.read("resources/quadfdi_fmu.json"))["components"]
            assert f"resources/{package}/{Path(compiled.twins.__file__).name}" in zf.namelist()
    run(unzipped["sensors"], {}, {}, 1, fmu_cases.DT)
    package = sys.modules["quadfdi_sensors"].QuadfdiSensors.components_package
    theirs = sys.modules[f"{package}.compiled"]
    assert theirs is not compiled and theirs.twins is not compiled.twins
    assert Path(theirs.twins.__file__).parent.parent.name == "resources"
    assert theirs.NATIVE == compiled.NATIVE and theirs.GAUSS_AGREES


def test_two_plant_instances_run_independently(unzipped):
    params_a = {"m_body": 0.6, "pos0[3]": -1.0}
    params_b = {"m_body": 0.8, "pos0[3]": -3.0, "n_substeps": 3}
    _, inputs = fmu_cases.case("plant")
    a, b = Fmu(unzipped["plant"], "plant_a"), Fmu(unzipped["plant"], "plant_b")
    series = {"a": [], "b": []}
    assert a.initialize(params_a, {n: v[0] for n, v in inputs.items()}) == OK
    assert b.initialize(params_b, {n: v[0] for n, v in inputs.items()}) == OK
    for k in range(fmu_cases.N_STEPS):
        for fmu, key in ((a, "a"), (b, "b")):
            if k == 0:
                series[key].append(fmu.get(fmu.outputs))
            fmu.set({n: v[k] for n, v in inputs.items()})
            assert fmu.step(k * fmu_cases.DT, fmu_cases.DT) == OK
            series[key].append(fmu.get(fmu.outputs))
    for fmu, key, params in ((a, "a", params_a), (b, "b", params_b)):
        want = fmu_cases.reference("plant", params, inputs)
        assert [list(row) for row in zip(*want.values())] == series[key]
        fmu.free()
    assert series["a"][-1] != series["b"][-1]


# --- errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name, parameters, words", [
    ("plant", {"m_body": -1.0}, ["plant.m_body", "-1.0", "within (0, inf]"]),
    ("plant", {"f_max": 0.0}, ["plant.f_max", "0.0", "within (0, inf]"]),
    ("plant", {"f_max": 1.0}, ["plant.f_max", "1.0", "greater than the hover thrust"]),
    ("controller", {"fault_law": 3}, ["controller.fault_law", "3", "within [0, 2]"]),
    ("detector", {"window1": 0.0}, ["detector.window1", "0.0", "within (0, 10]"]),
    ("trajectory", {"waypoint_time[3]": 0.5},
     ["trajectory.waypoint_time[3]", "0.5", "at or after waypoint_time[2] = 1 s"]),
    ("wind", {"turbulence_force": math.inf}, ["wind.turbulence_force", "inf", "a finite number"]),
])
def test_a_bad_parameter_stops_initialization_with_its_name_value_and_range(
        unzipped, name, parameters, words):
    fmu = Fmu(unzipped[name], f"bad_{name}")
    status = fmu.initialize(parameters, {})
    # fmi2Error, as FMI 2.0 asks (pythonfmu 0.7 alone returned fmi2Fatal for the exception; the
    # native layer returns the status of the message the FMU's code logged first)
    assert status == ERROR
    errors = [m for s, _, m in fmu.log if s == ERROR]
    assert len(errors) == 1 and all(w in errors[0] for w in words), fmu.log
    fmu.free()  # safe: fmus/pythonfmu07.py balances pythonfmu's double release


def _plant_ready(unzipped, name="plant_inputs"):
    fmu = Fmu(unzipped["plant"], name)
    assert fmu.initialize({}, {f"thrust_cmd[{i}]": 2.0 for i in range(1, 5)}) == OK
    return fmu


@pytest.mark.parametrize("inputs, dt, words", [
    ({"alpha[2]": 1.5}, 0.001, "input plant.alpha[2] = 1.5 is not allowed: within [0, 1]"),
    ({"alpha[4]": -0.1}, 0.001, "input plant.alpha[4] = -0.1 is not allowed: within [0, 1]"),
    ({"thrust_cmd[1]": math.nan}, 0.001,
     "input plant.thrust_cmd[1] = nan is not allowed: a finite number"),
    ({"wind_force[3]": -math.inf}, 0.001,
     "input plant.wind_force[3] = -inf is not allowed: a finite number"),
    ({}, 0.0, "communication step size = 0.0 is not allowed: a finite number > 0"),
    ({}, -0.001, "communication step size = -0.001 is not allowed: a finite number > 0"),
])
def test_a_bad_input_or_step_is_refused_without_advancing(unzipped, inputs, dt, words):
    fmu = _plant_ready(unzipped, f"plant_{len(inputs)}_{dt}")
    before = fmu.get(fmu.outputs)
    good = {n: (0.0 if n.startswith(("alpha", "wind")) else 2.0) for n in inputs}
    fmu.set(inputs)
    # fmi2Error: "the communication step could not be carried out at all" (FMI 2.0; pythonfmu
    # 0.7 alone returned fmi2Discard, a step computed only in part)
    assert fmu.step(0.0, dt) == ERROR
    assert [m for s, _, m in fmu.log if s == ERROR] == [words]
    assert fmu.get(fmu.outputs) == before
    fmu.set(good)
    assert fmu.step(0.0, 0.001) == OK
    reference = fmu_cases.reference("plant", {}, {f"thrust_cmd[{i}]": [2.0]
                                                  for i in range(1, 5)}, 1)
    assert fmu.get(fmu.outputs) == [series[-1] for series in reference.values()]
    fmu.free()


def test_a_fixed_parameter_set_while_stepping_is_refused_and_reported(unzipped):
    fmu = _plant_ready(unzipped, "plant_fixed")
    # fmi2Error, like the in-process slave's error (it was fmi2OK with an error message: a run
    # through fmpy went on with the value silently ignored)
    with pytest.raises(Exception, match="fmi2SetReal failed with status 3"):
        fmu.set({"m_body": 0.9})
    assert fmu.get(["m_body"]) == [0.68]
    assert any("plant.m_body is fixed" in m and "0.9 ignored" in m
               for s, _, m in fmu.log if s == ERROR)
    fmu.free()


# --- FMU state --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmu_state_and_its_serialization_restore_bit_identically(unzipped, name):
    parameters, inputs = fmu_cases.case(name)
    n, half, dt = fmu_cases.N_STEPS, fmu_cases.N_STEPS // 2, fmu_cases.DT
    fmu = Fmu(unzipped[name], f"{name}_state")

    def advance(f, k0):
        rows = []
        for k in range(k0, n):
            f.set({key: v[k] for key, v in inputs.items()})
            assert f.step(k * dt, dt) == OK
            rows.append(f.get(f.outputs))
        return rows

    assert fmu.initialize(parameters, {k: v[0] for k, v in inputs.items()}) == OK
    for k in range(half):
        fmu.set({key: v[k] for key, v in inputs.items()})
        assert fmu.step(k * dt, dt) == OK
    state = fmu.slave.getFMUstate()
    blob = fmu.slave.serializeFMUstate(state)
    assert json.loads(blob)["component"] == component_class(name).NAME
    first = advance(fmu, half)
    fmu.slave.setFMUstate(state)
    assert advance(fmu, half) == first
    fmu.slave.setFMUstate(fmu.slave.deSerializeFMUstate(blob))
    assert advance(fmu, half) == first
    fmu.slave.freeFMUstate(state)
    # into another instance, initialized with the default parameters: the state brings its own
    other = Fmu(unzipped[name], f"{name}_state_other")
    assert other.initialize({}, {}) == OK
    other.slave.setFMUstate(other.slave.deSerializeFMUstate(blob))
    assert other.get(list(parameters)) == list(parameters.values())
    assert advance(other, half) == first
    whole = run(unzipped[name], parameters, inputs, n, dt)
    assert [list(r) for r in zip(*whole.values())][half + 1:] == first
    fmu.free()
    other.free()


def test_a_foreign_or_corrupt_state_is_refused(unzipped):
    plant = _plant_ready(unzipped, "plant_foreign")
    wind = Fmu(unzipped["wind"], "wind_foreign")
    assert wind.initialize({}, {}) == OK
    blob = wind.slave.serializeFMUstate(wind.slave.getFMUstate())
    state = plant.slave.deSerializeFMUstate(blob)
    with pytest.raises(Exception, match="status 3"):  # fmi2Error, was fmi2Fatal
        plant.slave.setFMUstate(state)
    assert any("not a plant FMU state" in m for s, _, m in plant.log if s == ERROR)
    plant.free()
    plant = _plant_ready(unzipped, "plant_corrupt")
    with pytest.raises(Exception, match="status 3"):
        plant.slave.setFMUstate(plant.slave.deSerializeFMUstate(b"{not json"))
    assert any("serialized state is not valid JSON" in m for s, _, m in plant.log if s == ERROR)
    plant.free()
    wind.free()


# --- pythonfmu 0.7 reference counting -------------------------------------------------------
_STRESS = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from fmu_driver import Fmu, run, ERROR
plant = sys.argv[2]
for i in range(40):                 # findClass releases the module namespace once each time
    f = Fmu(plant, f"again{i}"); assert f.initialize({}, {}) == 0; f.free()
for i in range(20):                 # a Python exception makes pythonfmu release three objects twice
    f = Fmu(plant, f"bad{i}"); assert f.initialize({"m_body": -1.0}, {}) == ERROR; f.free()
inputs = json.loads(sys.argv[3])
print(json.dumps(run(plant, {}, inputs, 50, 0.001)))
"""


def test_many_instances_and_failures_leave_the_process_sound(unzipped):
    """Run apart: without the support module's balancing this crashes the interpreter."""
    _, inputs = fmu_cases.case("plant")
    proc = subprocess.run([sys.executable, "-c", _STRESS, str(HERE), str(unzipped["plant"]),
                           json.dumps(inputs)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout) == fmu_cases.reference("plant", {}, inputs, 50)


def test_the_staleness_check_finds_imports_in_every_nested_body():
    """What an FMU imports is read off its modules' statements, nested ones too (a lazy import
    in a method, a handler, a loop's else, a match case, an except* group)."""
    from quadfdi.fmus.build import _parsed_imports

    text = "\n".join([
        "import a.sub", "def f():", "    try:", "        import b", "    except ImportError:",
        "        import c", "    else:", "        from . import d", "    finally:",
        "        from .e import x", "    with open(x) as f:", "        import g",
        "    for i in y:", "        pass", "    else:", "        import h",
        "    class K:", "        def m(self):", "            import k", "    match v:",
        "        case 1:", "            import m", "try:", "    pass", "except* ValueError:",
        "    from n.o import p", "q = lambda: __import__('r')", "'''import s'''"])
    assert _parsed_imports.__wrapped__(text, "t") == (
        frozenset("a b c g h k m n".split()), frozenset("d e".split()))


def test_the_staleness_check_keeps_its_parses_in_the_fmu_folder(fmus, tmp_path, monkeypatch):
    """The imports a check parsed are kept in the folder's IMPORTS_CACHE by the texts' hashes: a
    later check (a fresh process: nothing known, nothing in memory) reads them instead of
    parsing, with the same verdict; an unreadable file is parsed past."""
    import shutil

    import quadfdi.fmus.build as B

    folder = tmp_path / "fmus"
    folder.mkdir()
    for p in fmus.values():
        shutil.copy2(p, folder / p.name)

    def fresh_process():
        monkeypatch.setattr(B, "_KNOWN", {})
        monkeypatch.setattr(B, "_USED", set())
        monkeypatch.setattr(B, "_PARSED", [])
        B._parsed_imports.cache_clear()

    def no_parsing(*a, **k):
        raise AssertionError("parsed")

    try:
        fresh_process()
        assert B.stale_fmus(folder) == []
        kept = json.loads((folder / B.IMPORTS_CACHE).read_text())
        assert len(kept) >= 10 and all(len(v) == 2 for v in kept.values())
        assert not list(folder.glob("*.tmp"))

        fresh_process()
        monkeypatch.setattr(B.ast, "parse", no_parsing)
        assert B.stale_fmus(folder) == []  # every text from the file

        (folder / B.IMPORTS_CACHE).write_text("{not json")
        fresh_process()
        with pytest.raises(AssertionError, match="parsed"):
            B.stale_fmus(folder)
    finally:
        B._parsed_imports.cache_clear()
