"""Parameter sets (.ssv): the project's sets are exactly what the generator makes of the Params
defaults, they validate against the SSP 1.0 schema, the SSD binds each component to its set,
and applying the bindings leaves every run's parameters unchanged; bound values are checked
(name, type, unit, range) and the scenario's parameters win over them."""
from __future__ import annotations

import json
import math
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from lxml import etree

from mocks import MOCK_SYSTEM, OPEN_LOOP
from quadfdi.components import component_class
from quadfdi.components.params import param_names, param_values
from quadfdi.orchestrator.run import build_master
from quadfdi.orchestrator.errors import InputFileError
from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM, load_scenario
from quadfdi.orchestrator.system.ssd import load_ssd
from quadfdi.components import component_names, parameter_set_file
from quadfdi.orchestrator.cli import main as cli
from quadfdi.orchestrator.system.parameter_sets import stale_files, write_all
from quadfdi.orchestrator.system.ssv import load_ssv

NAMES = component_names()
PARAMETER_SETS = {n: parameter_set_file(n) for n in NAMES}


def _schema(name: str) -> etree.XMLSchema:
    import fmpy

    return etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" / name)))


def test_sets_equal_what_the_generator_makes_of_the_defaults(tmp_path):
    assert stale_files(DEFAULT_SYSTEM) == []
    assert cli(["params", "--dir", str(DEFAULT_SYSTEM)]) == 0
    written = write_all(tmp_path)
    for path in written:
        assert path.read_bytes() == (DEFAULT_SYSTEM / path.name).read_bytes(), path.name
    (tmp_path / "wind.ssv").write_text((tmp_path / "wind.ssv").read_text().replace(
        'name="turbulence_tau" description="correlation time of the turbulence">'
        '<ssv:Real value="1.0"', 'name="turbulence_tau" description="correlation time of the '
        'turbulence"><ssv:Real value="2.0"'))
    assert stale_files(tmp_path) == [tmp_path / "wind.ssv"]
    assert cli(["params", "--dir", str(tmp_path)]) == 1


def test_every_detector_profile_carries_its_designed_gains():
    from quadfdi.components import detector_gains

    for profile, gains in detector_gains.GAINS.items():
        pset = load_ssv(DEFAULT_SYSTEM / f"detector_{profile}.ssv")
        values = pset.values()
        assert values["L[1,1]"] == gains["L"][0][0] and values["Xi[12,12]"] == gains["Xi"][11][11]
        assert values["noise_gain[7,1]"] == gains["noise_gain"][6][0]


def _same_numbers(a, b, path="") -> None:
    """Equal structure and numbers equal to the last few bits: the gains come from LAPACK, whose
    last digits move between numpy/scipy builds."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same_numbers(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same_numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=1e-8, abs_tol=1e-10), (path, a, b)
    else:
        assert a == b, path


def _module_values(text: str) -> dict:
    ns: dict = {}
    exec(compile(text, "<gains>", "exec"), ns)
    return {k: v for k, v in ns.items() if k.isupper()}


def test_design_rewrites_the_gains_module_it_read(tmp_path):
    from quadfdi.components import controller_gains, detector_gains
    from quadfdi.orchestrator.design import fault_gains_text, gains_text

    _same_numbers(_module_values(gains_text()),
                  _module_values(Path(detector_gains.__file__).read_text()))
    _same_numbers(_module_values(fault_gains_text()),
                  _module_values(Path(controller_gains.__file__).read_text()))


@pytest.mark.parametrize("path", sorted(DEFAULT_SYSTEM.glob("*.ssv")), ids=lambda p: p.name)
def test_ssv_validates_against_ssp_1_0_schema(path):
    schema = _schema("SystemStructureParameterValues.xsd")
    assert schema.validate(etree.parse(str(path))), schema.error_log


@pytest.mark.parametrize("path", [DEFAULT_SYSTEM / "SystemStructure.ssd",
                                  OPEN_LOOP / "SystemStructure.ssd",
                                  MOCK_SYSTEM / "SystemStructure.ssd"], ids=lambda p: p.parent.name)
def test_ssd_with_bindings_validates_against_ssp_1_0_schema(path):
    schema = _schema("SystemStructureDescription.xsd")
    assert schema.validate(etree.parse(str(path))), schema.error_log


def test_ssd_binds_each_component_to_its_set_and_keeps_the_step_annotation():
    system = load_ssd(DEFAULT_SYSTEM)
    for e in system.elements:
        assert [b.source for b in e.bindings] == [PARAMETER_SETS[e.stem]], e.name
        defaults = component_class(e.stem).default_params()
        assert list(e.start_values()) == param_names(defaults)
        assert e.start_values() == param_values(defaults)
    assert system.experiment.step_size == 0.001
    assert '<osp:FixedStepAlgorithm baseStepSize="0.001"/>' in \
        (DEFAULT_SYSTEM / "SystemStructure.ssd").read_text()
    detector = load_ssv(DEFAULT_SYSTEM / "detector_mocap.ssv")
    kinds = {p.name: (p.type, p.unit) for p in detector.parameters}
    # L[i,j] in (unit of x_i) / (s unit of x_j): psi from the phi rate error is dimensionless
    assert kinds["L[3,7]"] == ("Real", "1") and kinds["L[3,3]"] == ("Real", "1/s")
    assert kinds["monitor[1]"] == ("Integer", "")
    # Xi in N.s / (x_i x_j) (eq. 42 with rho_alpha in 1/(N.s)); it had no unit before
    assert kinds["Xi[1,1]"] == ("Real", "kg.m/(s.rad2)") and kinds["mass"] == ("Real", "kg")
    assert kinds["K_u3[4]"] == ("Real", "m") and kinds["K_l3[7]"] == ("Real", "rad/s")


def test_ssd_carries_omsimulators_fixed_step_master_beside_osps():
    """OMSimulator imports a system only with its own annotation on the system (without it:
    ``[NewSystem] internal error``); its step is libcosim's."""
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
    root = ET.parse(DEFAULT_SYSTEM / "SystemStructure.ssd").getroot()
    master = root.findall("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']"
                          "/oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", ns)
    assert len(master) == 1
    assert float(master[0].get("stepSize")) == load_ssd(DEFAULT_SYSTEM).experiment.step_size


def test_applying_the_bindings_gives_the_defaults(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"end": 0.01}))
    sc = load_scenario(path)
    for n in NAMES:
        defaults = component_class(n).default_params()
        assert sc.params[n] == defaults, n
        assert sc.bound[n] == param_values(defaults), n
        assert sc.parameters[n] == {}
    master = build_master(sc)
    for s in master.slaves:
        assert s.component.params == component_class(s.name).default_params()


def _system(tmp_path: Path, plant_set: str, wind_binding: str = "") -> Path:
    """The open-loop system with the plant bound to ``plant_set`` (an .ssv body) and optional
    extra bindings on the wind."""
    text = (OPEN_LOOP / "SystemStructure.ssd").read_text()
    marker = '<ssd:Component name="plant"'
    start = text.index(marker)
    end = text.index("</ssd:Connectors>", start) + len("</ssd:Connectors>")
    text = text[:end] + ('<ssd:ParameterBindings><ssd:ParameterBinding source="a.ssv"/>'
                         '<ssd:ParameterBinding source="b.ssv"/></ssd:ParameterBindings>') \
        + text[end:]
    if wind_binding:
        start = text.index('<ssd:Component name="wind"')
        end = text.index("</ssd:Connectors>", start) + len("</ssd:Connectors>")
        text = text[:end] + wind_binding + text[end:]
    (tmp_path / "SystemStructure.ssd").write_text(text)
    head = ('<ssv:ParameterSet version="1.0" name="{}" '
            'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"><ssv:Parameters>')
    units = ('</ssv:Parameters><ssv:Units><ssc:Unit name="kg"><ssc:BaseUnit kg="1"/></ssc:Unit>'
             '</ssv:Units></ssv:ParameterSet>')
    (tmp_path / "a.ssv").write_text(
        head.format("a") + '<ssv:Parameter name="m_body"><ssv:Real value="0.7" unit="kg"/>'
        '</ssv:Parameter><ssv:Parameter name="m_rotor"><ssv:Real value="0.01"/></ssv:Parameter>'
        + units)
    (tmp_path / "b.ssv").write_text(head.format("b") + plant_set + units)
    return tmp_path


def _load(tmp_path: Path, **extra):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"system": str(tmp_path), "end": 0.01, "stepSize": 0.001,
                                **extra}))
    return load_scenario(path)


def test_later_binding_wins_then_the_scenario_and_the_master_uses_them(tmp_path):
    _system(tmp_path, '<ssv:Parameter name="m_body"><ssv:Real value="0.75" unit="kg"/>'
            '</ssv:Parameter><ssv:Parameter name="n_substeps"><ssv:Integer value="2"/>'
            '</ssv:Parameter>',
            '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
            '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
            'SystemStructureParameterValues" version="1.0" name="inline"><ssv:Parameters>'
            '<ssv:Parameter name="gust_force[2]"><ssv:Real value="1.5" unit="N"/>'
            '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
            '</ssd:ParameterBinding></ssd:ParameterBindings>')
    sc = _load(tmp_path)
    plant = sc.params["plant"]
    assert (plant.m_body, plant.m_rotor, plant.n_substeps) == (0.75, 0.01, 2)
    assert sc.bound["plant"] == {"m_body": 0.75, "m_rotor": 0.01, "n_substeps": 2}
    assert sc.params["wind"].gust_force == (0.0, 1.5, 0.0)  # inline, unit from the SSD
    master = build_master(sc)
    assert master.slaves[0].component.params.m_body == 0.75

    sc = _load(tmp_path, parameters={"plant.m_body": 0.8})
    assert sc.params["plant"].m_body == 0.8 and sc.params["plant"].n_substeps == 2
    assert sc.parameters["plant"] == {"m_body": 0.8}


@pytest.mark.parametrize("body,field,value,allowed", [
    ('<ssv:Parameter name="eta0[4]"><ssv:Real value="0"/></ssv:Parameter>',
     "Parameter[eta0[4]]", "eta0[4]", "a parameter of plant"),
    ('<ssv:Parameter name="m_body"><ssv:Integer value="1"/></ssv:Parameter>',
     "Parameter[m_body]", "ssv:Integer 1", "ssv:Real"),
    ('<ssv:Parameter name="m_body"><ssv:Boolean value="true"/></ssv:Parameter>',
     "Parameter[m_body]", "ssv:Boolean True", "ssv:Real"),
    ('<ssv:Parameter name="m_body"><ssv:Real value="1_0"/></ssv:Parameter>',
     "Parameter[m_body]", "1_0", "xs:double"),
    ('<ssv:Parameter name="m_body"><ssv:Real value="INF"/></ssv:Parameter>',
     "Parameter[m_body]", "INF", "finite"),
    ('<ssv:Parameter name="m_body"><ssv:Real value="1" unit="lb"/></ssv:Parameter>',
     "Parameter[m_body]", "lb", "declared in ssv:Units"),
    ('<ssv:Parameter name="n_substeps"><ssv:Integer value="99999999999"/></ssv:Parameter>',
     "Parameter[n_substeps]", "99999999999", "2147483647"),
    ('<ssv:Parameter name="n_substeps"><ssv:Integer value="0"/></ssv:Parameter>',
     "Parameter[n_substeps]", 0, "within [1, 1000]"),
    ('<ssv:Parameter name="g"><ssv:String value="9.81"/></ssv:Parameter>',
     "Parameter[g]", "ssv:String", "not supported"),
    ('<ssv:Parameter name="g"><ssv:Real value="9.8"/></ssv:Parameter>'
     '<ssv:Parameter name="g"><ssv:Real value="9.81"/></ssv:Parameter>',
     "Parameter[g]", "g", "each parameter once"),
    ('<ssv:Parameter name="l_w"><ssv:Real value="0.1" unit="kg"/></ssv:Parameter>',
     "Parameter[l_w]", "kg", "'m', the unit of plant.l_w"),
], ids=["unknown-index", "integer-for-real", "boolean-for-real", "xs-double", "infinite",
        "undeclared-unit", "int-overflow", "integer-out-of-range", "string", "duplicate",
        "unit-mismatch"])
def test_bad_parameter_names_the_set_the_parameter_and_what_is_allowed(tmp_path, body, field,
                                                                        value, allowed):
    _system(tmp_path, body)
    with pytest.raises(InputFileError) as e:
        _load(tmp_path)
    assert e.value.file == str(tmp_path / "b.ssv")
    assert field in e.value.field and e.value.value == value
    assert allowed in e.value.allowed


def test_cross_field_rule_broken_by_a_set_names_the_set_unless_the_scenario_fixes_it(tmp_path):
    _system(tmp_path, '<ssv:Parameter name="f_max"><ssv:Real value="1.0"/>'
            '</ssv:Parameter>')  # within its own range (0, inf], below the hover thrust
    with pytest.raises(InputFileError) as e:
        _load(tmp_path)
    assert e.value.file == str(tmp_path / "b.ssv") and "Parameter[f_max]" in e.value.field
    assert "hover thrust" in e.value.allowed
    assert _load(tmp_path, parameters={"plant.f_max": 6.0}).params["plant"].f_max == 6.0
    with pytest.raises(InputFileError) as e:
        _load(tmp_path, parameters={"plant.f_max": 1.5})
    assert e.value.file == str(tmp_path / "s.json") and e.value.field == "parameters['plant.f_max']"


def test_unit_omitted_means_the_parameters_own_and_prefix_is_refused(tmp_path):
    _system(tmp_path, '<ssv:Parameter name="g"><ssv:Real value="9.8"/></ssv:Parameter>')
    assert _load(tmp_path).params["plant"].g == 9.8
    ssd = tmp_path / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('source="b.ssv"', 'source="b.ssv" prefix="plant."'))
    with pytest.raises(InputFileError) as e:
        _load(tmp_path)
    assert e.value.field.startswith("Component[plant].ParameterBinding") and \
        e.value.field.endswith(".prefix")
