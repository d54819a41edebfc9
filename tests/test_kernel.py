"""The master's compiled Jacobi step over FMUs (``orchestrator/_kernel.c``, ``kernel.py``): the
same FMI calls as the slaves' Python, so every run gives the same results, the same status and
the same messages with and without it: a plain run, overrides and biases on connected inputs
(which hand the steps back to the Python while they stand), termination requests before and
after the step, and a failing fmi2DoStep, fmi2GetReal and fmi2SetReal. It is what the quadrotor's
cosim runs step with.

The FMUs are ``c_fmus.py``'s numeric model (no Boolean or String output), compiled by the test.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import quadfdi.orchestrator.kernel as kernel
import quadfdi.orchestrator.master as master
from c_fmus import build_numeric_fmu
from quadfdi.orchestrator.run import run_scenario

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(kernel._kernel is None, reason="the kernel was not built")]

STEP = 0.1
# (output, input, SSP type) of a -> b, and b's y fed back into a's x with ``loop``
LINKS = (("y", "x", "Real"), ("m", "n", "Integer"), ("f", "e", "Enumeration"))


@pytest.fixture(scope="module")
def numeric_fmu(tmp_path_factory) -> Path:
    return build_numeric_fmu(tmp_path_factory.mktemp("numeric"))


def write_system(folder: Path, fmu: Path, loop: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "resources").mkdir(exist_ok=True)
    (folder / "resources" / "numeric.fmu").write_bytes(fmu.read_bytes())
    kinds = {"Real": '<ssc:Real unit="m"/>', "Integer": "<ssc:Integer/>",
             "Enumeration": '<ssc:Enumeration name="Level"/>'}
    connectors = "".join(
        f'<ssd:Connector name="{n}" kind="{k}">{kinds[t]}</ssd:Connector>'
        for o, i, t in LINKS for n, k in ((i, "input"), (o, "output")))
    comps = "".join(
        f'<ssd:Component name="{n}" type="application/x-fmu-sharedlibrary" '
        f'source="resources/numeric.fmu"><ssd:Connectors>{connectors}</ssd:Connectors>'
        '</ssd:Component>' for n in ("a", "b"))
    links = [("a", o, "b", i) for o, i, _ in LINKS] + ([("b", "y", "a", "x")] if loop else [])
    connections = "".join(f'<ssd:Connection startElement="{a}" startConnector="{o}" '
                          f'endElement="{b}" endConnector="{i}"/>' for a, o, b, i in links)
    (folder / "SystemStructure.ssd").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="numeric"
 xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
 xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
 xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
<ssd:System name="numeric"><ssd:Elements>{comps}</ssd:Elements>
<ssd:Connections>{connections}</ssd:Connections></ssd:System>
<ssd:Units><ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit></ssd:Units>
<ssd:DefaultExperiment startTime="0" stopTime="1"><ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{STEP}"/></osp:Algorithm></ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
""")
    return folder


def both(tmp_path: Path, monkeypatch, scenario: dict, system: Path) -> tuple[dict, dict]:
    """The run with the kernel and without it: (results.csv, summary) of each, and how many
    steps the kernel made."""
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps({"system": str(system), "end": 1.0, **scenario}))
    built = []
    steps = [0]
    make, step = kernel.jacobi_kernel, kernel.JacobiKernel.step

    def counting_make(*a):
        k = make(*a)
        built.append(k)
        return k

    def counting_step(self, *a):
        steps[0] += 1
        return step(self, *a)

    monkeypatch.setattr(master, "jacobi_kernel", counting_make)
    monkeypatch.setattr(kernel.JacobiKernel, "step", counting_step)
    got = {}
    for on in (True, False):
        monkeypatch.setattr(kernel, "ENABLED", on)
        out = tmp_path / f"kernel-{on}"
        report = run_scenario(path, engine="cosim", out=out, quiet=True, plots=False)
        summary = json.loads((out / "summary.json").read_text())
        for volatile in ("wall_time", "real_time_factor", "out"):
            summary.pop(volatile, None)
        got[on] = {"csv": (out / "results.csv").read_bytes(), "summary": summary,
                   "status": report["status"], "kernel": built[-1] is not None,
                   "kernel_steps": steps[0]}
        steps[0] = 0
    assert got[True]["kernel"] and not got[False]["kernel"]
    return got[True], got[False]


def same(fast: dict, slow: dict) -> None:
    assert fast["csv"] == slow["csv"]
    assert fast["summary"] == slow["summary"]
    assert fast["status"] == slow["status"]


def test_a_run_and_its_connected_overrides_and_biases_are_the_same(numeric_fmu, tmp_path,
                                                                   monkeypatch):
    """An override and a bias on b's connected x stop the kernel while they stand (the steps
    of 0.3-0.5 s and 0.7-0.8 s go through the Python); events on a's unconnected inputs do
    not."""
    system = write_system(tmp_path / "sys", numeric_fmu)
    fast, slow = both(tmp_path, monkeypatch, {"events": [
        {"time": 0.1, "model": "a", "variable": "x", "action": "override", "value": 1.5},
        {"time": 0.2, "model": "a", "variable": "n", "action": "bias", "value": 3},
        {"time": 0.3, "model": "b", "variable": "x", "action": "override", "value": -2.0},
        {"time": 0.5, "model": "b", "variable": "x", "action": "reset"},
        {"time": 0.7, "model": "b", "variable": "n", "action": "bias", "value": 4},
        {"time": 0.8, "model": "b", "variable": "n", "action": "reset"}]}, system)
    same(fast, slow)
    assert fast["status"] == "completed"
    assert fast["kernel_steps"] == 10 - 2 - 1  # not while b.x (2 steps) or b.n (1) is held
    assert slow["kernel_steps"] == 0


@pytest.mark.parametrize("finish_step", [False, True], ids=["before-the-step", "after-it"])
def test_a_termination_request_is_the_same(numeric_fmu, tmp_path, monkeypatch, finish_step):
    system = write_system(tmp_path / "sys", numeric_fmu)
    fast, slow = both(tmp_path, monkeypatch, {"parameters": {
        "b.stop_after": 4, "b.finish_step": finish_step}}, system)
    same(fast, slow)
    assert fast["summary"]["status"] == "completed"
    assert "'b' requested termination" in fast["summary"]["reason"]
    assert fast["summary"]["stop_time"] == pytest.approx(0.4)


@pytest.mark.parametrize("case, message", [
    ({"events": [{"time": 0.2, "model": "a", "variable": "n", "action": "override",
                  "value": -1}]},
     "slave 'a' failed at t = 0.2 s: fmi2DoStep returned fmi2Error: [error] n = -1 is "
     "negative"),
    ({"parameters": {"b.fail_get_after": 3}},
     "slave 'b' failed at t = 0.2 s: fmi2GetReal returned fmi2Error: [error] outputs "
     "unavailable after 3 steps"),
    ({"parameters": {"a.gain": 10.0, "b.gain": 10.0}, "loop": True},
     "fmi2SetReal returned fmi2Error: [error] x = "),
], ids=["do-step", "get", "set"])
def test_a_failing_call_is_reported_the_same(numeric_fmu, tmp_path, monkeypatch, case,
                                             message):
    """Each in the kernel's step (a's n is not connected: its override leaves the steps to the
    kernel): the same status, message and rows as the slaves' own calls give."""
    case = dict(case)
    system = write_system(tmp_path / "sys", numeric_fmu, loop=case.pop("loop", False))
    fast, slow = both(tmp_path, monkeypatch, case, system)
    same(fast, slow)
    assert fast["summary"]["status"] == "failed"
    assert message in fast["summary"]["error"]
    assert fast["kernel_steps"] == fast["summary"]["steps"] + 1  # it stopped in the last one


def test_the_quadrotor_steps_with_the_kernel_after_its_fault(tmp_path, monkeypatch):
    """The cosim engine's runs of the quadrotor: every step through the kernel, also after the
    fault event (an override of the plant's unconnected alpha[2]), with the same results."""
    from quadfdi.orchestrator.scenario import load_scenario

    sc = load_scenario(Path(__file__).parents[1] / "ssp" / "scenarios" / "square_rotor2_loss.json")
    fast, slow = both(tmp_path, monkeypatch, {
        "end": 0.08, "stepSize": 0.001, "defaults": {"model": "plant", "action": "override"},
        "events": [{"time": 0.04, "variable": "alpha[2]", "value": 1.0}]}, sc.system_path)
    same(fast, slow)
    assert fast["kernel_steps"] == 80


def test_a_slave_whose_calls_are_wrapped_keeps_them(numeric_fmu, tmp_path, monkeypatch):
    """A timer or a fault injected on one FmuSlave's do_step is honoured: the master steps
    that system through the slaves' Python."""
    from quadfdi.orchestrator.run import build_master
    from quadfdi.orchestrator.scenario import load_scenario

    system = write_system(tmp_path / "sys", numeric_fmu)
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps({"system": str(system), "end": 0.5}))
    sc = load_scenario(path)
    m = build_master(sc, engine="cosim")
    calls = []
    step = m.slaves[1].do_step
    m.slaves[1].do_step = lambda t, h: (calls.append(t), step(t, h))
    built = []
    make = kernel.jacobi_kernel
    monkeypatch.setattr(master, "jacobi_kernel", lambda *a: built.append(make(*a)) or built[-1])
    assert m.run(sc.n_steps, sc.events, []).status == "completed"
    assert built == [None] and len(calls) == 5
