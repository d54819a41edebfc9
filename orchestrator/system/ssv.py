"""SSP 1.0 parameter sets (``.ssv``): read them and check them against a component's Params.

Read: ``ssv:ParameterSet`` / ``ssv:Parameters`` / ``ssv:Parameter name`` with one of ``ssv:Real
value [unit]``, ``ssv:Integer value``, ``ssv:Boolean value``, ``ssv:String value``,
``ssv:Enumeration value`` (an item name); a Real's unit must be declared in the file's
``ssv:Units`` (for a set inline in an SSD: there or in the SSD's ``ssd:Units``). Binary values
are refused, as is a file with a DOCTYPE. The XML reader (:mod:`.xmlread`) never loads a DTD,
never resolves an entity and never touches the network.

Check, for a project component (:func:`apply_parameter_sets`): every parameter must be an FMI
name of the component's Params (``m_body``, ``L[3,7]``), of its type (ssv:Real for a Real,
ssv:Integer for an Integer), in its unit (an omitted unit means the parameter's own), and within
its range (``params.check_ranges``). For any other FMU (:func:`check_parameter_sets`) the same
against its model description (:class:`.variables.VariableTable`): a parameter or input that is
not constant, of its type (ssv:Enumeration by item name, or ssv:Integer by item value), in its
unit (where the FMU declares one), within its declared ``min``/``max``. Sets apply in binding
order; a later set wins. The project's own sets are generated from the Params defaults by
:mod:`.parameter_sets`.

Every problem is an :class:`InputFileError` naming the file, the element (with its line), the
value found and what is allowed.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Sequence

from lxml import etree

from ...components.params import (ParameterError, check_ranges, names_text, param_meta,
                                  param_values, with_values)
from ..errors import InputFileError
from .xmlread import SSC_NS, SSV, SSV_NS, parse_units, read_xml, where

__all__ = [
    "SSV_NS",
    "SSC_NS",
    "PARAMETER_SET_TYPE",
    "Parameter",
    "ParameterSet",
    "load_ssv",
    "parse_parameter_set",
    "apply_parameter_sets",
    "check_parameter_sets",
]

_SSV = SSV
#: the MIME type of an SSP parameter set (ssd:ParameterBinding type)
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
# xs:double and xs:int lexical forms (Python's float() would also take "1_0" or "infinity")
_DOUBLE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?INF|NaN")
_INT = re.compile(r"[+-]?\d+")
_BOOLEAN = {"true": True, "false": False, "1": True, "0": False}


class Parameter(NamedTuple):
    """One parameter of a set: FMI name, type ('Real'|'Integer'|'Boolean'|'String'|
    'Enumeration'), value (an Enumeration's item name), unit ('' for none given) and the line of
    its ssv:Parameter element."""

    name: str
    type: str
    value: Any
    unit: str = ""
    line: int | None = None

    @property
    def where(self) -> str:
        return f"Parameter[{self.name}] (line {self.line})"


@dataclass(frozen=True)
class ParameterSet:
    """A parsed parameter set: the file it came from (a path, or ``archive.ssp!/member``), its
    name, its parameters in file order and its declared units (name -> base-unit exponents)."""

    file: str
    name: str
    parameters: tuple[Parameter, ...]
    units: dict = field(default_factory=dict)

    def values(self) -> dict[str, Any]:
        """``{fmi_name: value}`` in file order."""
        return {p.name: p.value for p in self.parameters}


def load_ssv(path: str | Path, label: str | None = None) -> ParameterSet:
    """Parse the .ssv file at ``path``; ``label`` is the name used in messages (default: the
    path)."""
    file = label or str(path)
    return parse_parameter_set(file, read_xml(file, path, "a parameter set"))


def parse_parameter_set(file: Any, root: etree._Element,
                        outer_units: dict | None = None) -> ParameterSet:
    """A :class:`ParameterSet` from an ``ssv:ParameterSet`` element (a file's root or inline in
    an SSD, where ``outer_units`` are the SSD's declared units)."""
    if root.tag != _SSV + "ParameterSet":
        raise InputFileError(file, "root element", etree.QName(root).text,
                             "ssv:ParameterSet of SSP 1.0")
    version = root.get("version", "")
    if not re.fullmatch(r"1[.][0-9]+(-.*)?", version):
        raise InputFileError(file, where(root, "version"), version, "1.x (SSP 1.0)")
    units = parse_units(file, root.find(_SSV + "Units"))
    known = {**(outer_units or {}), **units}
    block = root.find(_SSV + "Parameters")
    if block is None:
        raise InputFileError(file, where(root), "no ssv:Parameters", "one ssv:Parameters element")
    out: list[Parameter] = []
    seen: dict[str, int] = {}
    for el in block:
        if not isinstance(el.tag, str):
            continue
        if el.tag != _SSV + "Parameter":
            raise InputFileError(file, where(el), etree.QName(el).text, "ssv:Parameter")
        name = el.get("name", "")
        if not name:
            raise InputFileError(file, where(el, "name"), name, "a non-empty parameter name")
        if name in seen:
            raise InputFileError(file, where(el, "name"), name,
                                 f"each parameter once (also at line {seen[name]})")
        seen[name] = el.sourceline
        out.append(_parameter(file, el, name, known))
    return ParameterSet(str(file), root.get("name", ""), tuple(out), units)


def _parameter(file: Any, el: etree._Element, name: str, units: dict) -> Parameter:
    typed = [t for t in el if isinstance(t.tag, str) and t.tag != _SSV + "Annotations"]
    allowed = ", ".join(f"ssv:{t}" for t in _TYPES)
    if len(typed) != 1:
        raise InputFileError(file, where(el), f"{len(typed)} value elements",
                             f"exactly one of {allowed}")
    t = typed[0]
    kind = etree.QName(t).localname if t.tag.startswith(_SSV) else etree.QName(t).text
    if kind not in _TYPES:
        raise InputFileError(file, where(el), f"ssv:{kind}" if t.tag.startswith(_SSV) else kind,
                             allowed + " (Binary is not supported)")
    text = t.get("value")
    at = f"{where(el)}.{kind}.value"
    if text is None:
        raise InputFileError(file, at, None, "a value attribute")
    unit = ""
    if kind == "String":
        return Parameter(name, kind, text, unit, el.sourceline)
    text = text.strip()
    if kind == "Enumeration":
        if not text:
            raise InputFileError(file, at, text, "the name of an enumeration item")
        return Parameter(name, kind, text, unit, el.sourceline)
    if kind == "Real":
        if not _DOUBLE.fullmatch(text):
            raise InputFileError(file, at, text, "a real number (xs:double)")
        value: Any = float(text.replace("INF", "inf"))
        if not math.isfinite(value):
            raise InputFileError(file, at, text, "a finite real number")
        unit = t.get("unit", "")
        if unit and unit not in units:
            raise InputFileError(file, f"{where(el)}.Real.unit", unit,
                                 "a unit declared in ssv:Units: " + (", ".join(units) or "none"))
    elif kind == "Integer":
        if not _INT.fullmatch(text) or not -2**31 <= int(text) < 2**31:
            raise InputFileError(file, at, text, "an integer within [-2147483648, 2147483647]")
        value = int(text)
    else:
        if text not in _BOOLEAN:
            raise InputFileError(file, at, text, "true | false | 1 | 0")
        value = _BOOLEAN[text]
    return Parameter(name, kind, value, unit, el.sourceline)


def apply_parameter_sets(sets: Sequence[ParameterSet], params: Any, component: str,
                         ) -> tuple[Any, dict[str, tuple[ParameterSet, Parameter]]]:
    """``params`` with the values of ``sets`` applied in order (a later set wins), and where
    each applied value came from (``{fmi_name: (set, parameter)}``).

    Checks each parameter's name, type and unit against the Params metadata and every value's
    range (``params.check_ranges``); cross-field rules are left to the component's constructor.
    """
    values = param_values(params)
    metas = param_meta(params)
    origin: dict[str, tuple[ParameterSet, Parameter]] = {}
    for pset in sets:
        for p in pset.parameters:
            meta = metas.get(p.name)
            if meta is None:
                raise InputFileError(pset.file, p.where + ".name", p.name,
                                     f"a parameter of {component}: " + names_text(values))
            kind = meta.get("type", "Real")
            if p.type in ("String", "Enumeration"):
                raise InputFileError(pset.file, p.where, f"ssv:{p.type}",
                                     f"ssv:{kind} ({component}.{p.name} is {_article(kind)}; "
                                     f"{p.type} values are not supported by the project's "
                                     "components)")
            if p.type != kind:
                raise InputFileError(pset.file, p.where, f"ssv:{p.type} {p.value!r}",
                                     f"ssv:{kind} ({component}.{p.name} is {_article(kind)})")
            unit = meta.get("unit", "")
            if p.unit and p.unit != unit:
                raise InputFileError(pset.file, p.where + ".Real.unit", p.unit,
                                     f"{unit!r}, the unit of {component}.{p.name}"
                                     if unit else f"no unit ({component}.{p.name} has none)")
            origin[p.name] = (pset, p)
    try:
        out = with_values(params, {n: p.value for n, (_, p) in origin.items()})
    except ParameterError as e:  # types are checked above; a Params with other coercion rules
        pset, p = origin[e.name]
        raise InputFileError(pset.file, p.where, e.value, e.allowed) from None
    try:
        check_ranges(out, component)
    except ParameterError as e:
        if e.name not in origin:
            raise
        pset, p = origin[e.name]
        raise InputFileError(pset.file, f"{p.where}.{p.type}.value", e.value,
                             f"{component}.{e.name} {e.allowed}") from None
    return out, origin


def check_parameter_sets(sets: Sequence[ParameterSet], table: Any, component: str,
                         ) -> tuple[dict[str, Any], dict[str, tuple[ParameterSet, Parameter]]]:
    """The values of ``sets`` for an FMU whose variables are ``table``
    (:class:`.variables.VariableTable`), in the form the slave sets them, a later set winning;
    and where each came from. Checks each parameter's name, causality and variability (a
    parameter or input that is not constant), type, unit and declared range."""
    from .variables import check_value

    settable = table.settable
    values: dict[str, Any] = {}
    origin: dict[str, tuple[ParameterSet, Parameter]] = {}
    for pset in sets:
        for p in pset.parameters:
            var = table.get(p.name)
            if var is None or not var.settable:
                what = f"{table.label} has no such variable" if var is None else \
                    f"{table.label} has it as {var.causality}, {var.variability}"
                raise InputFileError(pset.file, p.where + ".name", p.name,
                                     f"a parameter or input of {component} that is not "
                                     f"constant ({what}): " + (names_text(settable) or "none"))
            value = p.value
            if var.type == "Enumeration" and p.type == "Integer":
                pass  # an item by its value
            elif p.type != var.type:
                raise InputFileError(pset.file, p.where, f"ssv:{p.type} {p.value!r}",
                                     f"ssv:{var.type} ({component}.{p.name} is "
                                     f"{_article(var.type)})")
            if p.unit and var.unit and p.unit != var.unit:  # a variable without a unit: any
                raise InputFileError(pset.file, p.where + ".Real.unit", p.unit,
                                     f"{var.unit!r}, the unit of {component}.{p.name}")
            value, allowed = check_value(var, value, f"{component}.{p.name}")
            if allowed is not None:
                raise InputFileError(pset.file, f"{p.where}.{p.type}.value", p.value, allowed)
            values[p.name] = value
            origin[p.name] = (pset, p)
    return values, origin


def _article(kind: str) -> str:
    return f"an {kind}" if kind[0] in "AEIOU" else f"a {kind}"
