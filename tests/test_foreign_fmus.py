"""FMUs the project did not write, in our master: every FMI 2.0 type (Real, Integer, Boolean,
String, Enumeration) as input, output and parameter, connected and driven by scenario events,
checked against the FMU's modelDescription.xml; the same time series as fmpy.simulate_fmu and
libcosim; a termination request ends the run as completed; an FMU's error names the FMU, the
call, the time and the FMU's own message.

The FMU is ``c_fmus.py``'s small C model, compiled by the test with the system's C compiler.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import fmpy
import numpy as np
import pytest

from c_fmus import build_typed_fmu
from quadfdi.orchestrator.cli import main
from quadfdi.orchestrator.errors import InputFileError, NotAvailableError
from quadfdi.orchestrator.libcosim_reference import run_libcosim
from quadfdi.orchestrator.run import run_scenario
from quadfdi.orchestrator.scenario import load_scenario
from quadfdi.orchestrator.system.variables import VariableTable, check_value

pytestmark = [pytest.mark.integration]

# output -> (input it feeds, SSP type, type attributes)
LINKS = {"y": ("x", "Real", 'unit="m"'), "m": ("n", "Integer", ""), "c": ("b", "Boolean", ""),
         "label": ("s", "String", ""), "f": ("e", "Enumeration", 'name="Level"')}
OUTPUTS = ("y", "m", "c", "label", "f", "steps")
STEP = 0.1


@pytest.fixture(scope="module")
def typed_fmu(tmp_path_factory) -> Path:
    return build_typed_fmu(tmp_path_factory.mktemp("typed"))


def _connectors(enum: bool, steps: bool = True) -> str:
    rows = [(i, "input", t, a) for o, (i, t, a) in LINKS.items()] + \
        [(o, "output", t, a) for o, (i, t, a) in LINKS.items()]
    if steps:
        rows.append(("steps", "output", "Integer", ""))
    return "".join(f'<ssd:Connector name="{n}" kind="{k}"><ssc:{t} {a}/></ssd:Connector>'
                   for n, k, t, a in rows if enum or t != "Enumeration")


def write_system(folder: Path, fmu: Path, *, instances=("a",), connect=False, enum=True,
                 ssv: str | None = None, replace: tuple[str, str] | None = None) -> Path:
    """A system folder: ``instances`` of the typed FMU (``a`` bound to ``a.ssv`` when given),
    with ``connect`` a's outputs feeding b's inputs; ``replace`` edits the SSD text."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "resources").mkdir(exist_ok=True)
    (folder / "resources" / "typed_model.fmu").write_bytes(fmu.read_bytes())
    comps = []
    for name in instances:
        binding = ('<ssd:ParameterBindings><ssd:ParameterBinding source="a.ssv"/>'
                   '</ssd:ParameterBindings>') if name == "a" and ssv else ""
        comps.append(f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/typed_model.fmu"><ssd:Connectors>{_connectors(enum)}'
                     f'</ssd:Connectors>{binding}</ssd:Component>')
    links = "".join(f'<ssd:Connection startElement="a" startConnector="{o}" endElement="b" '
                    f'endConnector="{i}"/>' for o, (i, t, _) in LINKS.items()
                    if connect and (enum or t != "Enumeration"))
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="typed"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
 xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
 xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
<ssd:System name="typed"><ssd:Elements>{"".join(comps)}</ssd:Elements>
<ssd:Connections>{links}</ssd:Connections></ssd:System>
<ssd:Units><ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit><ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit></ssd:Units>
<ssd:DefaultExperiment startTime="0" stopTime="1"><ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{STEP}"/></osp:Algorithm></ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    (folder / "SystemStructure.ssd").write_text(text)
    if ssv:
        (folder / "a.ssv").write_text(
            '<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet version="1.0" name="a" '
            'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"><ssv:Units>'
            '<ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit></ssv:Units>'
            f'<ssv:Parameters>{ssv}</ssv:Parameters></ssv:ParameterSet>\n')
    return folder


def write_scenario(folder: Path, system: Path, name="scenario.json", **fields) -> Path:
    fields.setdefault("end", 1.0)
    path = folder / name
    path.write_text(json.dumps({"system": str(system), **fields}))
    return path


def read_results(path: Path, types: dict[str, str]) -> dict[str, list]:
    """results.csv as typed columns (``types``: name -> FMI type; others are Real)."""
    conv = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": lambda v: v == "1",
            "String": str}
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    names = rows[0]
    cols = {n: [r[i] for r in rows[1:]] for i, n in enumerate(names)}
    return {n: [conv[types.get(n, "Real")](v) for v in c] for n, c in cols.items()}


def _types(scenario) -> dict[str, str]:
    return {f"{m}.{n}": v.type for m, t in scenario.tables.items()
            for n, v in t.outputs.items()}


SSV_ALL = ('<ssv:Parameter name="offset"><ssv:Integer value="5"/></ssv:Parameter>'
           '<ssv:Parameter name="gain"><ssv:Real value="2.5" unit=""/></ssv:Parameter>')

# a's inputs: one event of each kind on each type (a bias only where it adds: Real, Integer)
EVENTS = [
    {"time": 0.2, "variable": "x", "value": 1.5},
    {"time": 0.3, "variable": "n", "value": 4},
    {"time": 0.4, "variable": "b", "value": True},
    {"time": 0.5, "variable": "e", "value": "high"},
    {"time": 0.6, "variable": "x", "action": "bias", "value": 0.25},
    {"time": 0.6, "variable": "n", "action": "bias", "value": 2},
    {"time": 0.7, "variable": "b", "action": "reset"},
    {"time": 0.8, "variable": "e", "value": 2},
]
PARAMETERS = {"a.gain": 3.0, "a.invert": True, "a.prefix": "P:", "a.level0": "mid"}


def test_the_model_description_is_the_table(typed_fmu):
    t = VariableTable.of_fmu(typed_fmu)
    assert {n: (v.causality, v.type) for n, v in t.inputs.items()} == {
        "x": ("input", "Real"), "n": ("input", "Integer"), "b": ("input", "Boolean"),
        "s": ("input", "String"), "e": ("input", "Enumeration")}
    assert (t.get("x").unit, t.get("x").min, t.get("x").max) == ("m", -1000.0, 1000.0)
    assert t.get("e").items == (("low", 1), ("mid", 2), ("high", 3))
    assert t.get("prefix").start == "n=" and t.get("invert").start is False
    assert set(t.settable) == {"gain", "offset", "invert", "prefix", "level0", "stop_after",
                               "finish_step", "fail_get_after", "x", "n", "b", "s", "e"}
    assert check_value(t.get("e"), "high", "a.e") == (3, None)
    assert check_value(t.get("e"), 4, "a.e")[1] == "an item of a.e: low (1), mid (2), high (3)"
    assert check_value(t.get("b"), 1, "a.b")[1] == "true or false (a.b is a Boolean)"
    assert check_value(t.get("gain"), 11.0, "a.gain")[1] == "within [0, 10] (a.gain)"


def test_every_type_equals_fmpy_simulate_fmu(typed_fmu, tmp_path):
    """One instance, its inputs driven by events, parameters of every type from the scenario
    and an .ssv: every output at every step equals fmpy's (String outputs: fmpy records none;
    checked against the model's rule)."""
    system = write_system(tmp_path / "sys", typed_fmu, ssv=SSV_ALL)
    path = write_scenario(tmp_path, system, defaults={"model": "a", "action": "override"},
                          events=EVENTS, parameters=PARAMETERS)
    out = tmp_path / "out"
    s = run_scenario(path, engine="cosim", out=out, quiet=True)
    assert s["status"] == "completed" and s["steps"] == 10
    ours = read_results(out / "results.csv", _types(load_scenario(path)))

    # fmpy: the same inputs as piecewise-constant signals (a jump written as two rows at one
    # time; fmpy applies the value after it at that time, as our events act from their step;
    # a bias adds to the unconnected input's own value, its start 0)
    changes = [(0.2, {"x": 1.5}), (0.3, {"n": 4}), (0.4, {"b": True}), (0.5, {"e": 3}),
               (0.6, {"x": 0.25, "n": 2}), (0.7, {"b": False}), (0.8, {"e": 2})]
    now = {"x": 0.0, "n": 0, "b": False, "e": 1}
    rows = [(0.0, *now.values())]
    for t, new in changes:
        rows.append((t, *now.values()))
        now.update(new)
        rows.append((t, *now.values()))
    rows.append((1.0, *now.values()))
    signals = np.array(rows, dtype=[("time", np.float64), ("x", np.float64), ("n", np.int32),
                                    ("b", np.bool_), ("e", np.int32)])
    ref = fmpy.simulate_fmu(str(typed_fmu), stop_time=1.0, output_interval=STEP, input=signals,
                            start_values={"gain": 3.0, "invert": True, "prefix": "P:",
                                          "level0": 2, "offset": 5},
                            output=["y", "m", "c", "f", "steps"])
    assert len(ref) == 11
    # y adds the FMU's time: fmpy's clock is k * 0.1 (float), ours libcosim's integer
    # nanoseconds, so the two differ by the ulps of t (measured: 2.2e-16), the inputs not at all
    worst = max(abs(float(ref["y"][k]) - ours["a.y"][k]) for k in range(11))
    assert worst <= 4 * math.ulp(1.0)
    assert [float(ref["time"][k]) for k in range(11)] == pytest.approx(ours["time"], abs=1e-15)
    for name in ("m", "c", "f", "steps"):
        assert [type(ours[f"a.{name}"][0])(v) for v in ref[name]] == ours[f"a.{name}"], name
    # the String output: prefix + s + "#" + steps (s stays "")
    assert ours["a.label"] == ["-"] + [f"P:#{k}" for k in range(1, 11)]
    # the events acted: the Boolean flipped the xor, the Enumeration item by name
    assert ours["a.c"] == [False] + [True] * 4 + [False] * 3 + [True] * 3  # invert xor b
    assert ours["a.y"][3] == pytest.approx(3.0 * 1.5 + 0.3)
    # the summary fits the system: statistics of every output
    v = s["variables"]
    assert v["a.steps"] == {"type": "Integer", "first": 0, "final": 10, "changes": 10,
                            "min": 0, "max": 10, "mean": 5.0}
    assert v["a.label"]["values"][:2] == ["-", "P:#1"] and v["a.c"]["type"] == "Boolean"
    assert (out / "outputs_1.png").is_file() and "outputs_1.png" in s["files"]


def test_connected_every_type_equals_libcosim(typed_fmu, tmp_path):
    """Two instances, a's Real, Integer, Boolean and String outputs feeding b's inputs, events
    on a's inputs of each type: our master and libcosim give the same outputs at every step."""
    system = write_system(tmp_path / "sys", typed_fmu, instances=("a", "b"), connect=True,
                          enum=False, ssv=SSV_ALL)
    events = [{"time": 0.2, "variable": "x", "value": 1.5},
              {"time": 0.3, "variable": "n", "action": "bias", "value": 3},
              {"time": 0.4, "variable": "b", "value": True},
              {"time": 0.5, "variable": "s", "value": "hello"},
              {"time": 0.7, "variable": "b", "action": "reset"},
              {"time": 0.8, "variable": "s", "value": "wörld, \"quoted\""}]
    path = write_scenario(tmp_path, system, defaults={"model": "a", "action": "override"},
                          events=events, parameters={"b.gain": 0.5, "b.prefix": "B:",
                                                     "a.invert": True})
    out = tmp_path / "out"
    s = run_scenario(path, engine="cosim", out=out, quiet=True)
    assert s["status"] == "completed"
    ours = read_results(out / "results.csv", _types(load_scenario(path)))
    times, lc = run_libcosim(None, path)
    assert times == ours["time"]
    compared, worst = 0, 0.0
    for name, values in lc.items():
        for k, v in enumerate(values):
            if v is None:  # libcosim's Boolean and String series start at step 1
                assert k == 0 and name.split(".")[1] in ("c", "label")
                continue
            if isinstance(v, float):
                worst = max(worst, abs(v - ours[name][k]))
            else:
                assert type(ours[name][k])(v) == ours[name][k], (name, k)
            compared += 1
    assert worst == 0.0
    assert {n.split(".")[1] for n in lc} == {"y", "m", "c", "label", "steps"}
    assert compared == 10 * 11 - 4  # 2 instances x 5 outputs x 11 rows, less 4 row-0 values
    # b got a's String through the connection, one step later (Jacobi)
    k = 10
    assert ours["b.label"][k] == f"B:{ours['a.label'][k - 1]}#{k}"
    assert ours["a.label"][k] == 'n=wörld, "quoted"#10'


def test_an_enumeration_connection_runs_here_and_libcosim_is_refused(typed_fmu, tmp_path):
    system = write_system(tmp_path / "sys", typed_fmu, instances=("a", "b"), connect=True)
    path = write_scenario(tmp_path, system, events=[
        {"time": 0.3, "model": "a", "variable": "e", "action": "override", "value": "mid"}])
    out = tmp_path / "out"
    for engine in ("cosim", "inprocess"):  # foreign FMUs run as FMUs with either engine
        s = run_scenario(path, engine=engine, out=out / engine, quiet=True, plots=False)
        assert s["status"] == "completed"
    sc = load_scenario(path)
    ours = read_results(out / "cosim" / "results.csv", _types(sc))
    assert ours == read_results(out / "inprocess" / "results.csv", _types(sc))
    # b.f from a.f of the step before (Jacobi), by the model's rule with level0 = 1
    assert ours["b.f"][1:] == [(ours["a.f"][k - 1] + k) % 3 + 1 for k in range(1, 11)]
    # a.f from its input e: the start item low (1) until the override to mid (2) at 0.3 s
    assert ours["a.f"][1:] == [((1 if k <= 3 else 2) + k) % 3 + 1 for k in range(1, 11)]
    with pytest.raises(NotAvailableError, match="Enumeration.*a.e|Enumeration.*connector"):
        run_libcosim(None, path)


@pytest.mark.parametrize("finish_step", [False, True], ids=["before-the-step", "after-it"])
def test_a_termination_request_completes_the_run(typed_fmu, tmp_path, capsys, finish_step):
    """Asked at the start of the 4th step (nothing done: the run ends at its start) or at the
    end of the 3rd (the step counts, as with the Reference FMU Stair): both end at 0.3 s with
    fmpy's rows."""
    system = write_system(tmp_path / "sys", typed_fmu)
    path = write_scenario(tmp_path, system,
                          parameters={"a.stop_after": 3, "a.finish_step": finish_step},
                          events=[{"time": 0.1, "model": "a", "variable": "x",
                                   "action": "override", "value": 1.0}])
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["stop_time"] == pytest.approx(0.3)
    assert s["steps"] == 3
    assert "'a' requested termination" in s["reason"]
    assert "stop_after = 3 steps reached at t = 0.3 s" in s["reason"]
    assert "requested termination" in printed
    ours = read_results(out / "results.csv", _types(load_scenario(path)))
    assert ours["time"] == [0.0, 0.1, 0.2, 0.3]
    ref = fmpy.simulate_fmu(str(typed_fmu), stop_time=1.0, output_interval=STEP,
                            start_values={"stop_after": 3, "finish_step": finish_step},
                            input=np.array([(0.0, 0.0), (0.1, 0.0), (0.1, 1.0), (1.0, 1.0)],
                                           dtype=[("time", np.float64), ("x", np.float64)]),
                            output=["y", "steps"])
    assert list(ref["time"][:4]) == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert float(ref["time"][-1]) == pytest.approx(0.3)  # fmpy stops there too
    assert [float(v) for v in ref["y"][:4]] == ours["a.y"]
    assert [int(v) for v in ref["steps"][:4]] == ours["a.steps"]


def test_an_fmu_error_names_the_fmu_the_call_the_time_and_its_message(typed_fmu, tmp_path):
    system = write_system(tmp_path / "sys", typed_fmu)
    path = write_scenario(tmp_path, system, events=[
        {"time": 0.2, "model": "a", "variable": "n", "action": "override", "value": -1}])
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["stop_time"] == pytest.approx(0.2)
    assert s["error"] == ("slave 'a' failed at t = 0.2 s: fmi2DoStep returned fmi2Error: "
                          "[error] n = -1 is negative")
    kept = read_results(out / "results.csv", _types(load_scenario(path)))
    assert kept["time"] == [0.0, 0.1, 0.2]  # every step before the failure


def test_record_from_the_scenario_and_the_command_line(typed_fmu, tmp_path, capsys):
    system = write_system(tmp_path / "sys", typed_fmu)
    path = write_scenario(tmp_path, system, record=["a.y", "a.label"])
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert "2 outputs recorded: a.y in [0, 1], final 1" in capsys.readouterr().out
    with (out / "results.csv").open() as f:
        assert f.readline().strip() == "time,a.y,a.label"
        assert f.readline().strip() == '0,0,"-"'  # reals in their shortest exact text
    assert main(["run", str(path), "--out", str(out), "--record", "a.steps", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert list(s["variables"]) == ["a.steps"]
    assert main(["run", str(path), "--out", str(out), "--record", "a.x", "--quiet"]) == 2
    assert "record[0] = 'a.x' is not allowed: an output of a: y, m, c, label, f, steps" in \
        capsys.readouterr().err


# (what is changed, the file the message names, its field, its value)
BAD = {
    "unknown-event-variable": ({"events": [{"time": 0.1, "model": "a", "variable": "z",
                                            "action": "override", "value": 1}]},
                               None, "scenario", "events[0].variable", "z"),
    "event-on-an-output": ({"events": [{"time": 0.1, "model": "a", "variable": "y",
                                        "action": "override", "value": 1}]},
                           None, "scenario", "events[0].variable", "y"),
    "string-for-a-boolean": ({"events": [{"time": 0.1, "model": "a", "variable": "b",
                                          "action": "override", "value": "yes"}]},
                             None, "scenario", "events[0].value", "yes"),
    "bias-on-a-string": ({"events": [{"time": 0.1, "model": "a", "variable": "s",
                                      "action": "bias", "value": "x"}]},
                         None, "scenario", "events[0].action", "bias"),
    "unknown-enumeration-item": ({"events": [{"time": 0.1, "model": "a", "variable": "e",
                                              "action": "override", "value": "max"}]},
                                 None, "scenario", "events[0].value", "max"),
    "override-beyond-declared-max": ({"events": [{"time": 0.1, "model": "a", "variable": "x",
                                                  "action": "override", "value": 2000}]},
                                     None, "scenario", "events[0].value", 2000),
    "parameter-beyond-declared-max": ({"parameters": {"a.gain": 11}}, None, "scenario",
                                      "parameters['a.gain']", 11),
    "parameter-of-wrong-type": ({"parameters": {"a.invert": 1}}, None, "scenario",
                                "parameters['a.invert']", 1),
    "parameter-that-is-an-output": ({"parameters": {"a.y": 1.0}}, None, "scenario",
                                    "parameters['a.y']", "a.y"),
    "record-an-input": ({"record": ["a.x"]}, None, "scenario", "record[0]", "a.x"),
    "ssv-wrong-type": ({}, '<ssv:Parameter name="offset"><ssv:Real value="5"/></ssv:Parameter>',
                       "a.ssv", "Parameter[offset]", "ssv:Real 5.0"),
    "ssv-unknown-name": ({}, '<ssv:Parameter name="offst"><ssv:Integer value="5"/>'
                         '</ssv:Parameter>', "a.ssv", "Parameter[offst]", "offst"),
    "ssv-unit-mismatch": ({}, '<ssv:Parameter name="x"><ssv:Real value="5" unit="m"/>'
                          '</ssv:Parameter><ssv:Parameter name="gain"><ssv:Real value="5" '
                          'unit="m"/></ssv:Parameter>', "a.ssv", "Parameter[gain]", "m"),
    "ssv-output": ({}, '<ssv:Parameter name="steps"><ssv:Integer value="5"/></ssv:Parameter>',
                   "a.ssv", "Parameter[steps]", "steps"),
    "ssv-enumeration-item": ({}, '<ssv:Parameter name="level0"><ssv:Enumeration value="top"/>'
                             '</ssv:Parameter>', "a.ssv", "Parameter[level0]", "top"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_checked_against_the_model_description(typed_fmu, tmp_path, capsys,
                                                            case):
    """``quadfdi check`` and ``quadfdi run`` refuse the same input with the same one line."""
    changes, ssv, file, field, value = BAD[case]
    system = write_system(tmp_path / "sys", typed_fmu, ssv=ssv)
    path = write_scenario(tmp_path, system, **changes)
    with pytest.raises(InputFileError) as e:
        load_scenario(path)
    assert Path(e.value.file).name == ("scenario.json" if file == "scenario" else file)
    assert e.value.field.startswith(field) and e.value.value == value, str(e.value)
    lines = []
    for argv in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "o")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is not allowed:" in err[0]
        lines.append(err[0].split(": error: ", 1)[1])
    assert lines[0] == lines[1] == str(e.value)


@pytest.mark.parametrize("old,new,value,allowed", [
    ('<ssd:Connector name="n" kind="input"><ssc:Integer /></ssd:Connector>',
     '<ssd:Connector name="n" kind="input"><ssc:Real /></ssd:Connector>', "Real",
     "type: typed_model.fmu (modelDescription.xml) has 'Integer'"),
    ('<ssd:Connector name="x" kind="input"><ssc:Real unit="m"/></ssd:Connector>',
     '<ssd:Connector name="x" kind="input"><ssc:Real unit="s"/></ssd:Connector>', "s",
     "unit: typed_model.fmu (modelDescription.xml) has 'm'"),
    ('<ssd:Connector name="y" kind="output">', '<ssd:Connector name="yy" kind="output">',
     "output", "an output of typed_model.fmu (modelDescription.xml): y, m, c, label, f, steps"),
    ('<ssd:Connector name="n" kind="input">', '<ssd:Connector name="n" kind="output">',
     "output", "kind: typed_model.fmu (modelDescription.xml) has 'input'"),
], ids=["type", "unit", "unknown", "kind"])
def test_ssd_connectors_are_checked_against_the_model_description(typed_fmu, tmp_path, capsys,
                                                                  old, new, value, allowed):
    system = write_system(tmp_path / "sys", typed_fmu, replace=(old, new))
    path = write_scenario(tmp_path, system)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Component[a].Connector[" in err[0] and allowed in err[0]
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    run_err = capsys.readouterr().err.strip().splitlines()
    assert len(run_err) == 1 and run_err[0].endswith(err[0])
    assert f"= {value!r} is not allowed" in err[0]


def test_check_names_what_each_component_was_checked_against(typed_fmu, tmp_path, capsys):
    system = write_system(tmp_path / "sys", typed_fmu, instances=("a", "b"), connect=True)
    path = write_scenario(tmp_path, system)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "ok (10 steps of 0.1 s, 0 events" in out
    assert "  a: foreign FMU, checked against typed_model.fmu (modelDescription.xml)" in out
    assert "  b: foreign FMU" in out


def test_a_missing_variable_is_named_before_the_first_step(typed_fmu):
    """The master's own error path (not the scenario's checks): the message names the variable
    and the FMU, with no time yet."""
    from quadfdi.orchestrator.errors import SlaveError
    from quadfdi.orchestrator.slaves.fmu import FmuSlave

    slave = FmuSlave("a", typed_fmu, {"zz": 1.0})
    try:
        with pytest.raises(SlaveError) as e:
            slave.setup(0.0, 1.0)
    finally:
        slave.terminate()
    assert str(e.value) == "slave 'a' failed before the first step: no variable 'zz' in typed.fmu"
