"""Post-build step: complete the modelDescription.xml that pythonfmu 0.7 writes.

pythonfmu writes no ``unit`` attributes, no ``UnitDefinitions``, no ``InitialUnknowns`` and
16-digit start values (not always the double they came from). :func:`finish_fmu` rewrites the
file inside the FMU with, per variable, the unit, exact start values (``repr``) and the allowed
range (``min``/``max``), plus the unit definitions (SI base-unit exponents, :func:`base_units`),
the default experiment and the model structure: no output depends on an input at a
communication point, and in Initialization Mode each depends on what its component declares
(``Component.INITIAL_DEPENDENCIES``).
"""
from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..components.units import BASE_UNITS, base_units

__all__ = ["finish_fmu", "DEFAULT_EXPERIMENT"]

#: startTime, stopTime, stepSize written into every FMU, s
DEFAULT_EXPERIMENT = (0.0, 20.0, 0.001)


def _number(value: Any, kind: str) -> str:
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def _rewrite(root: ET.Element, variables: dict[str, dict], description: str, guid: str) -> None:
    root.set("guid", guid)
    root.set("description", description)
    cosim = root.find("CoSimulation")
    for el in root.findall("UnitDefinitions") + root.findall("DefaultExperiment"):
        root.remove(el)

    units: set[str] = set()
    outputs: list[int] = []
    mv = root.find("ModelVariables")
    index_of = {sv.get("name"): i for i, sv in enumerate(mv.findall("ScalarVariable"), start=1)}
    for index, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        try:
            meta = variables[name]
        except KeyError:
            raise ValueError(f"variable {name!r} of the model description has no metadata") \
                from None
        typed = sv[0]
        kind = typed.tag
        if meta.get("description"):
            sv.set("description", meta["description"])
        if kind == "Real" and meta.get("unit"):
            base_units(meta["unit"])  # fails on a unit that cannot be written as SI
            typed.set("unit", meta["unit"])
            units.add(meta["unit"])
        if "start" in meta and typed.get("start") is not None:
            typed.set("start", _number(meta["start"], kind))
        for attr in ("min", "max"):
            if meta.get(attr) is not None:
                typed.set(attr, _number(meta[attr], kind))
        if sv.get("causality") == "output":
            outputs.append(index)

    after = list(root).index(cosim) + 1
    if units:
        ud = ET.Element("UnitDefinitions")
        for u in sorted(units):
            unit_el = ET.SubElement(ud, "Unit", name=u)
            ET.SubElement(unit_el, "BaseUnit", {k: str(v) for k, v in sorted(
                base_units(u).items(), key=lambda kv: BASE_UNITS.index(kv[0]))})
        root.insert(after, ud)
    start, stop, step = DEFAULT_EXPERIMENT
    de = ET.Element("DefaultExperiment", startTime=repr(start), stopTime=repr(stop),
                    stepSize=repr(step))
    anchor = root.find("LogCategories")
    if anchor is None:
        anchor = root.find("UnitDefinitions") if units else cosim
    root.insert(list(root).index(anchor) + 1, de)

    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    if outputs:
        # outputs change only in fmi2DoStep (components.instance): no direct feedthrough at
        # communication points
        out_el = ET.SubElement(ms, "Outputs")
        for i in outputs:
            ET.SubElement(out_el, "Unknown", index=str(i), dependencies="")
        # initial="calculated": computed in Initialization Mode from what the component
        # declares (inputs and parameters, the knowns there); no attribute: from all of them
        names = {i: n for n, i in index_of.items()}
        init_el = ET.SubElement(ms, "InitialUnknowns")
        for i in outputs:
            deps = variables[names[i]].get("initial_dependencies")
            attrs = {"index": str(i)}
            if deps is not None:
                attrs["dependencies"] = " ".join(str(k) for k in sorted(index_of[d]
                                                                         for d in deps))
            ET.SubElement(init_el, "Unknown", attrs)


def finish_fmu(fmu: Path, variables: dict[str, dict], *, description: str, guid: str) -> None:
    """Rewrite ``fmu``'s modelDescription.xml in place (see the module docstring).

    ``variables`` maps every FMI variable name to ``{"unit", "min", "max", "start",
    "description"}`` (None or absent where not applicable).
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    _rewrite(root, variables, description, guid)
    ET.indent(root, space="  ")
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    with tempfile.NamedTemporaryFile(dir=fmu.parent, suffix=".fmu", delete=False) as tmp:
        tmp_path = Path(tmp.name)
    try:
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp_path, "w",
                                                          zipfile.ZIP_DEFLATED) as dst:
            dst.writestr("modelDescription.xml", xml)
            for info in src.infolist():
                if info.filename != "modelDescription.xml":
                    dst.writestr(info.filename, src.read(info.filename),
                                 compress_type=zipfile.ZIP_DEFLATED)
        shutil.copymode(fmu, tmp_path)
        shutil.move(tmp_path, fmu)
    finally:
        tmp_path.unlink(missing_ok=True)
