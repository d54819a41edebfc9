"""What each component declares its outputs depend on is what they depend on, and the FMUs say
exactly that; every Real variable of every FMU has a unit.

A master that orders its calls by the FMUs' ``ModelStructure`` (OMSimulator builds a graph from
it) sees an algebraic loop wherever an output is declared to depend on an input: a declaration
of "everything" makes plant, controller and detector one loop. Here each input and parameter of
every registered component is perturbed in initialization, and after a step, at four operating
points; an output that moves must have been declared to depend on it (soundness), and each
declared input must move its output at one of the points (no invented loop).
"""
from __future__ import annotations

import math
import random
import zipfile
from xml.etree import ElementTree as ET

import pytest

from quadfdi.components import component_class, component_names
from quadfdi.components.errors import ParameterError
from quadfdi.components.instance import Instance
from quadfdi.components.interface import initial_dependencies
from quadfdi.components.params import param_meta, param_values
from quadfdi.components.units import base_units, derived_unit

NAMES = component_names()


def _initial(cls, params: dict, inputs: list):
    """Outputs after initialization with ``params`` over the defaults and ``inputs``; None when
    the parameters are not allowed."""
    inst = Instance(cls, params)
    inst.enter_initialization()
    for i, v in enumerate(inputs):
        inst.set_input(i, v)
    try:
        inst.exit_initialization()
    except ParameterError:
        return None, None
    return list(inst.outputs()), inst


def _nudge(value, lo, hi, kind):
    """A nearby allowed value."""
    if kind == "Integer":
        up = value + 1
        return up if hi is None or up <= hi else value - 1
    d = 1e-3 * max(1.0, abs(value))
    return value + d if hi is None or value + d <= hi else value - d


def _points(cls):
    """Operating points ``(parameters, inputs)``: the defaults with the inputs' start values,
    and three with every Real parameter and input moved off its default (nothing at a
    convenient zero; inputs moderate, small, large), Integer inputs one up (a fault mode) on the
    first and every other one up on the two others; then the Integer inputs through every
    value on the small and the large ones."""
    defaults = param_values(cls.default_params())
    meta = param_meta(cls.default_params())
    points = [({}, [v.start for v in cls.INPUTS])]
    rng = random.Random(f"dependencies:{cls.NAME}")
    tries = 0
    while len(points) < 4:
        tries += 1
        assert tries < 200, f"{cls.NAME}: no allowed operating point found"
        params = {}
        for n, v in defaults.items():
            m = meta[n]
            if m.get("type", "Real") != "Real":
                continue
            x = v * (1.0 + 0.1 * rng.random()) + 0.01 * rng.random()
            lo, hi = m.get("lo"), m.get("hi")
            params[n] = min(max(x, lo if lo is not None else -math.inf),
                            hi if hi is not None else math.inf)
        inputs = []
        for v in cls.INPUTS:
            if v.type == "Integer":  # all one up, then every other one (with small Reals
                # too: a fault decision without an isolated rotor where nothing saturates)
                k = sum(w.type == "Integer" for w in cls.INPUTS[:len(inputs)])
                inputs.append(v.start + (1 if len(points) < 2 or k % 2 == 0 else 0))
            else:  # large enough to reach the components' limits, moderate, small
                x = rng.uniform(-1.0, 1.0) * {1: 2.0, 2: 0.1}.get(len(points), 100.0)
                inputs.append(min(max(x, v.lo), v.hi))
        if _initial(cls, params, inputs)[0] is not None:
            points.append((params, inputs))
    # Integer inputs with a range (a mode, a rotor index) through every value, on the points with
    # small and with large Reals: a dependency that only a given rotor's fault mode shows is seen
    ints = [v for v in cls.INPUTS if v.type == "Integer" and not math.isinf(v.hi)]
    top = max((int(v.hi - v.start) for v in ints), default=1)
    for params, reals in (points[2], points[3]):  # small and large Reals
        for j in range(1 if reals is points[3][1] else 2, top + 1):
            inputs = [min(v.start + j, v.hi) if v.type == "Integer" else x
                      for v, x in zip(cls.INPUTS, reals)]
            if _initial(cls, params, inputs)[0] is not None:
                points.append((params, inputs))
    return points


@pytest.mark.parametrize("name", NAMES)
def test_initial_outputs_depend_on_what_the_component_declares(name):
    cls = component_class(name)
    declared = initial_dependencies(cls)
    assert all(d is not None for d in declared.values()), f"{name} declares nothing"
    outputs = [v.name for v in cls.OUTPUTS]
    input_names = [v.name for v in cls.INPUTS]
    meta = param_meta(cls.default_params())
    seen: dict[str, set[str]] = {o: set() for o in outputs}
    for n_point, (params, inputs) in enumerate(_points(cls)):
        base, _ = _initial(cls, params, inputs)
        values = dict(param_values(cls.default_params()), **params)
        for k, known in enumerate(input_names):
            v = cls.INPUTS[k]
            moved = list(inputs)
            moved[k] = _nudge(inputs[k], None if math.isinf(v.lo) else v.lo,
                              None if math.isinf(v.hi) else v.hi, v.type)
            got, _ = _initial(cls, params, moved)
            seen_now = {o for o, a, b in zip(outputs, base, got) if a != b}
            for o in seen_now:
                seen[o].add(known)
        # parameters at the defaults and at one point off them (hundreds of them: lean)
        for known, value in (values.items() if n_point < 2 else ()):
            m = meta[known]
            nudged = _nudge(value, m.get("lo"), m.get("hi"), m.get("type", "Real"))
            got, _ = _initial(cls, dict(params, **{known: nudged}), inputs)
            if got is None:
                continue  # not an allowed value at this point: nothing to observe
            for o, a, b in zip(outputs, base, got):
                if a != b:
                    seen[o].add(known)
    for o in outputs:
        undeclared = seen[o] - set(declared[o])
        assert not undeclared, f"{name}.{o} moves with {sorted(undeclared)}, not declared"
        # an input whose effect needs a given discrete mode (the estimate of the one rotor
        # isolated) is declared as a "may depend" (FMI's ModelStructure is an over-estimate) and
        # need not be seen at these points; every other declared input must be
        conditional = set(getattr(cls, "CONDITIONAL_INPUTS", ()))
        declared_inputs = {k for k in declared[o] if k in input_names
                           and k.split("[")[0] not in conditional}
        assert declared_inputs <= seen[o], \
            f"{name}.{o}: declared on {sorted(declared_inputs - seen[o])}, never seen to move"


@pytest.mark.parametrize("name", NAMES)
def test_no_output_follows_an_input_set_after_a_step(name):
    """No direct feedthrough at communication points: outputs belong to the last step."""
    cls = component_class(name)
    for params, inputs in _points(cls):
        _, inst = _initial(cls, params, inputs)
        inst.do_step(0.0, 0.001)
        before = list(inst.outputs())
        for k, v in enumerate(cls.INPUTS):
            inst.set_input(k, _nudge(inputs[k], None, None, v.type))
        assert inst.outputs() == before


# --- the FMUs ---------------------------------------------------------------------------------
def _md(path):
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.integration
@pytest.mark.parametrize("name", NAMES)
def test_model_structure_is_the_declared_one(fmus, name):
    cls = component_class(name)
    root = _md(fmus[name])
    svs = list(root.find("ModelVariables"))
    index = {sv.get("name"): i for i, sv in enumerate(svs, start=1)}
    ms = root.find("ModelStructure")
    outputs = [v.name for v in cls.OUTPUTS]
    assert [svs[int(u.get("index")) - 1].get("name") for u in ms.find("Outputs")] == outputs
    assert all(u.get("dependencies") == "" for u in ms.find("Outputs"))
    want = initial_dependencies(cls)
    got = {}
    for u in ms.find("InitialUnknowns"):
        deps = u.get("dependencies").split()
        assert deps == sorted(deps, key=int)  # FMI: ordered by index
        got[svs[int(u.get("index")) - 1].get("name")] = {svs[int(d) - 1].get("name")
                                                         for d in deps}
    assert got == {o: set(d) for o, d in want.items()}
    for deps in got.values():  # knowns only: inputs and parameters (initial exact)
        assert all(svs[index[d] - 1].get("causality") in ("input", "parameter") for d in deps)


def test_plant_controller_and_detector_form_no_loop_in_initialization():
    """The closed loop of the SSD, by the declared dependencies: the plant's state does not
    depend on its commands, the detector's decision not on anything."""
    plant = initial_dependencies(component_class("plant"))
    detector = initial_dependencies(component_class("detector"))
    assert all(not set(d) & {f"thrust_cmd[{i}]" for i in range(1, 5)} for d in plant.values())
    assert all(d == () for d in detector.values())


@pytest.mark.integration
@pytest.mark.parametrize("name", NAMES)
def test_every_real_variable_has_a_defined_unit(fmus, name):
    root = _md(fmus[name])
    defined = {u.get("name"): {k: int(v) for k, v in u.find("BaseUnit").attrib.items()}
               for u in root.find("UnitDefinitions")}
    reals = [sv for sv in root.find("ModelVariables") if sv[0].tag == "Real"]
    assert reals
    for sv in reals:
        unit = sv[0].get("unit")
        assert unit, f"{name}.{sv.get('name')} has no unit"
        assert defined[unit] == base_units(unit)


@pytest.mark.integration
def test_detector_elements_carry_their_states_units(fmus):
    units = {sv.get("name"): sv[0].get("unit") for sv in _md(fmus["detector"]).iter(
        "ScalarVariable")}
    state = ["rad"] * 3 + ["m"] * 3 + ["rad/s"] * 3 + ["m/s"] * 3
    for base in ("residual", "bound_upper", "bound_lower", "K_u3", "K_l3"):
        assert [units[f"{base}[{i}]"] for i in range(1, 13)] == state
    # L: from the output error of state j to the rate of estimate i; Xi: N.s / (x_i x_j)
    assert units["L[1,1]"] == "1/s" and units["L[7,1]"] == "1/s2"
    assert units["L[10,2]"] == "m/(s2.rad)" == derived_unit(("m/s", 1), ("s", -1), ("rad", -1))
    assert base_units(units["Xi[7,7]"]) == {"kg": 1, "m": 1, "s": 1, "rad": -2}
    assert base_units(units["Xi[10,10]"]) == {"kg": 1, "s": 1, "m": -1}


@pytest.mark.integration
def test_validate_reports_units_structure_and_the_native_layer(fmus, capsys):
    from quadfdi.orchestrator.cli import main
    assert main(["validate", str(fmus["plant"]), str(fmus["detector"])]) == 0
    out = capsys.readouterr().out
    from fmpy import read_model_description

    n_real = sum(v.type == "Real" for v in read_model_description(str(fmus["detector"]))
                 .modelVariables)
    assert f"units: {n_real} of {n_real} Real variables" in out  # 204 of them had none
    assert "eta[i] <- no input; parameters eta0[i]" in out
    assert "thrust[i] <- inputs alpha[i]; parameters m_body, m_rotor, g" in out
    assert "fault, rotor <- nothing" in out
    assert "outputs at communication points: 23 depend on no input" in out
    assert out.count("linux64: the native layer") == 2


@pytest.mark.integration
def test_validate_refuses_a_real_without_unit(fmus, tmp_path, capsys):
    from quadfdi.orchestrator.cli import main
    bad = tmp_path / "wind.fmu"
    with zipfile.ZipFile(fmus["wind"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'<Real unit="N.m"', b'<Real', 1)
            dst.writestr(info, data)
    assert main(["validate", str(bad)]) == 2
    assert "Real variable wind_moment[1] has no unit" in capsys.readouterr().out
