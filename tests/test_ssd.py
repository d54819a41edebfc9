"""The SSP system description: valid against the SSP 1.0 schemas, in agreement with the
component classes, parsed safely, and refused with a precise error when wrong."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from lxml import etree

from mocks import MOCK_SYSTEM, OPEN_LOOP
from quadfdi.components import component_class
from quadfdi.orchestrator.errors import InputFileError
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM
from quadfdi.orchestrator.system.connectors import check_connectors
from quadfdi.orchestrator.system.ssd import load_ssd

SSD = DEFAULT_SYSTEM / "SystemStructure.ssd"


def _schema() -> etree.XMLSchema:
    import fmpy

    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    return etree.XMLSchema(etree.parse(str(xsd)))


@pytest.mark.parametrize("path", [SSD, OPEN_LOOP / "SystemStructure.ssd",
                                  MOCK_SYSTEM / "SystemStructure.ssd"], ids=lambda p: p.parent.name)
def test_ssd_validates_against_ssp_1_0_schema(path):
    schema = _schema()
    assert schema.validate(etree.parse(str(path))), schema.error_log


def test_project_ssd_model():
    system = load_ssd(DEFAULT_SYSTEM)
    assert [e.name for e in system.elements] == ["plant", "sensors", "controller", "detector",
                                                 "trajectory", "wind"]
    assert all(e.source == f"resources/{e.name}.fmu" for e in system.elements)
    assert system.experiment.start == 0.0
    assert system.experiment.stop == 20.0
    assert system.experiment.step_size == 0.001
    pairs = {(c.start_element, c.end_element) for c in system.connections}
    # the controller and the detector see the plant through the sensors only
    assert pairs == {("trajectory", "controller"), ("plant", "sensors"), ("sensors", "controller"),
                     ("sensors", "detector"), ("controller", "plant"), ("controller", "detector"),
                     ("detector", "controller"), ("wind", "plant")}
    # detector -> controller: fault, rotor and the four estimates alpha_hat
    assert len(system.connections) == 10 + 12 + 12 + 12 + 4 + 4 + 2 + 4 + 6
    ends = {(c.end_element, c.end_connector) for c in system.connections}
    assert ("plant", "alpha[2]") not in ends  # the fault comes from the scenario
    assert ("controller", "fault") in ends and ("controller", "rotor") in ends
    # libcosim needs the literal prefixes
    text = SSD.read_text()
    assert "<ssd:Connection " in text and "<ssc:Real " in text
    assert '<osp:FixedStepAlgorithm baseStepSize="0.001"/>' in text


@pytest.mark.parametrize("name", ["plant", "sensors", "trajectory", "wind", "controller", "detector"])
def test_ssd_connectors_agree_with_component_classes(name):
    system = load_ssd(DEFAULT_SYSTEM)
    problems = check_connectors(system, {name: component_class(name)})
    assert problems == [], "\n".join(map(str, problems))


def test_open_loop_ssd_agrees_with_classes():
    system = load_ssd(OPEN_LOOP)
    classes = {e.name: component_class(e.stem) for e in system.elements}
    assert check_connectors(system, classes) == []


def test_check_connectors_reports_drift():
    from quadfdi.components.interface import Component, Var

    class Drifted(Component):
        INPUTS = (Var("x", "m", ""),)  # SSD says unit '1'
        OUTPUTS = (Var("y", "1", "", "Integer"), Var("extra", "1", ""))

    system = load_ssd(MOCK_SYSTEM)
    problems = {(p.connector, p.aspect) for p in check_connectors(system, {"relay": Drifted})}
    assert problems == {("x", "unit"), ("y", "type"), ("extra", "missing in SSD")}


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "SystemStructure.ssd"
    p.write_text(text, encoding="utf-8")
    return p


def _mock_text() -> str:
    return (MOCK_SYSTEM / "SystemStructure.ssd").read_text()


def test_doctype_and_entities_are_refused(tmp_path):
    text = _mock_text().replace(
        "<ssd:SystemStructureDescription",
        '<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY big "xxxxxxxxxx">]>\n'
        "<ssd:SystemStructureDescription", 1).replace('name="mock"', 'name="&big;"', 1)
    with pytest.raises(InputFileError) as e:
        load_ssd(_write(tmp_path, text))
    assert e.value.field == "DOCTYPE"
    assert "SystemStructure.ssd" in str(e.value)


def test_external_dtd_is_refused(tmp_path):
    text = _mock_text().replace(
        "<ssd:SystemStructureDescription",
        '<!DOCTYPE x SYSTEM "http://example.invalid/x.dtd">\n<ssd:SystemStructureDescription', 1)
    with pytest.raises(InputFileError, match="DOCTYPE"):
        load_ssd(_write(tmp_path, text))


@pytest.mark.parametrize("old,new,field,value", [
    ('endConnector="x"/>\n      <ssd:Connection startElement="relay"',
     'endConnector="nope"/>\n      <ssd:Connection startElement="relay"',
     "endConnector", "relay.nope"),
    ('startElement="counter" startConnector="c" endElement="relay" endConnector="x"',
     'startElement="relay" startConnector="x" endElement="counter" endConnector="c"',
     "startConnector", "relay.x (kind input)"),
    ('startElement="counter"', 'startElement="ghost"', "startElement", "ghost"),
    ('name="time" kind="output"><ssc:Real unit="s"/>', 'name="time" kind="output"><ssc:Real unit="h"/>',
     "unit", "h"),
    ('name="flag" kind="input"><ssc:Integer/>', 'name="flag" kind="sideways"><ssc:Integer/>',
     "kind", "sideways"),
    ('name="x" kind="input"><ssc:Real unit="1"/></ssd:Connector>\n          <ssd:Connector name="z"',
     'name="x" kind="input"><ssc:Integer/></ssd:Connector>\n          <ssd:Connector name="z"',
     "Connection", "relay.y (Real) -> log.x (Integer)"),
    ('name="x" kind="input"><ssc:Real unit="1"/></ssd:Connector>\n          <ssd:Connector name="z"',
     'name="x" kind="input"><ssc:Real unit="s"/></ssd:Connector>\n          <ssd:Connector name="z"',
     "Connection", "relay.y [1] -> log.x [s]"),
    ('baseStepSize="0.1"', 'baseStepSize="-1"', "baseStepSize", "-1"),
    ('<ssd:Connection startElement="relay" startConnector="y" endElement="log" endConnector="x"/>',
     '<ssd:Connection startElement="relay" startConnector="y" endElement="log" endConnector="x"/>'
     '<ssd:Connection startElement="counter" startConnector="c" endElement="log" endConnector="x"/>',
     "endConnector", "log.x"),
], ids=["unknown-connector", "input-to-output", "unknown-element", "undeclared-unit", "bad-kind",
        "type-mismatch", "unit-mismatch", "negative-step", "input-fed-twice"])
def test_bad_ssd_names_file_field_and_value(tmp_path, old, new, field, value):
    text = _mock_text()
    assert old in text
    path = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(InputFileError) as e:
        load_ssd(path)
    assert e.value.file == str(path)
    assert field in e.value.field
    assert e.value.value == value
    assert e.value.allowed


def test_malformed_and_missing_ssd(tmp_path):
    with pytest.raises(InputFileError, match="well-formed XML"):
        load_ssd(_write(tmp_path, _mock_text()[:-40]))
    with pytest.raises(InputFileError, match="SystemStructure.ssd"):
        load_ssd(tmp_path / "nowhere")


def test_ssp_archive_loads(tmp_path):
    ssp = tmp_path / "mock.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.write(MOCK_SYSTEM / "SystemStructure.ssd", "SystemStructure.ssd")
    system = load_ssd(ssp)
    assert [e.name for e in system.elements] == ["counter", "relay", "log"]
    assert system.experiment.step_size == 0.1
