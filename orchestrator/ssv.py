"""SSP 1.0 parameter sets (``.ssv``): read them, check them against a component's Params, and
generate the project's sets from the Params defaults.

Read: ``ssv:ParameterSet`` / ``ssv:Parameters`` / ``ssv:Parameter name`` with one of ``ssv:Real
value [unit]``, ``ssv:Integer value``, ``ssv:Boolean value``; a Real's unit must be declared in
the file's ``ssv:Units`` (for a set inline in an SSD: there or in the SSD's ``ssd:Units``).
String, Enumeration and Binary values are refused, as is a file with a DOCTYPE. The XML reader
is :mod:`.ssd`'s: it never loads a DTD, never resolves an entity and never touches the network.

Check (:func:`apply_parameter_sets`): every parameter must be an FMI name of the component's
Params (``m_body``, ``L[3,7]``), of its type (ssv:Real for a Real, ssv:Integer for an Integer),
in its unit (an omitted unit means the parameter's own), and within its range
(``base.check_ranges``). Sets apply in binding order; a later set wins.

Generate: ``python -m quadfdi.orchestrator.ssv --write`` writes :data:`PARAMETER_SETS` into
``ssp/`` from the defaults of each component's Params (``components/*.py``); without
``--write`` it reports the files that differ from what it would write (exit 1).

Every problem is an :class:`InputFileError` naming the file, the element (with its line), the
value found and what is allowed.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, NamedTuple, Sequence
from xml.sax.saxutils import quoteattr

from lxml import etree

from ..components.base import ParameterError, check_ranges, param_meta, param_values, with_values
from .errors import InputFileError
from .ssd import parse_units, parse_xml, where

__all__ = [
    "SSV_NS",
    "SSC_NS",
    "PARAMETER_SET_TYPE",
    "DEFAULT_DIR",
    "PARAMETER_SETS",
    "UNITS",
    "Parameter",
    "ParameterSet",
    "load_ssv",
    "parse_parameter_set",
    "apply_parameter_sets",
    "ssv_text",
    "write_parameter_set",
    "write_all",
    "stale_files",
    "main",
]

SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
_SSV = "{%s}" % SSV_NS
_SSC = "{%s}" % SSC_NS
#: the MIME type of an SSP parameter set (ssd:ParameterBinding type)
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
#: the project's system folder, where the generated sets live
DEFAULT_DIR = Path(__file__).resolve().parents[1] / "ssp"
#: component (SSD source stem) -> the parameter set file generated from its Params defaults
PARAMETER_SETS = {
    "plant": "airframe.ssv",
    "controller": "controller.ssv",
    "detector": "detector.ssv",
    "trajectory": "trajectory.ssv",
    "wind": "wind.ssv",
}
#: SI base-unit exponents of every unit the components use (ssc:BaseUnit attributes)
UNITS = {
    "1": {},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N/(rad/s)2": {"kg": 1, "m": 1, "rad": -2},
    "1/(N.s)": {"kg": -1, "m": -1, "s": 1},
}
_TYPES = ("Real", "Integer", "Boolean")
_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# xs:double and xs:int lexical forms (Python's float() would also take "1_0" or "infinity")
_DOUBLE = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?INF|NaN")
_INT = re.compile(r"[+-]?\d+")
_BOOLEAN = {"true": True, "false": False, "1": True, "0": False}


class Parameter(NamedTuple):
    """One parameter of a set: FMI name, type ('Real'|'Integer'|'Boolean'), value, unit ('' for
    none given) and the line of its ssv:Parameter element."""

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
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputFileError(file, "(file)", str(path), "an existing .ssv file") from None
    except OSError as e:
        raise InputFileError(file, "(file)", str(path), f"a readable .ssv file ({e})") from None
    root = parse_xml(file, data, "a parameter set")
    return parse_parameter_set(file, root)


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
                             allowed + " (String, Enumeration and Binary are not supported)")
    text = t.get("value")
    at = f"{where(el)}.{kind}.value"
    if text is None:
        raise InputFileError(file, at, None, "a value attribute")
    text = text.strip()
    unit = ""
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


def _short_names(names: Iterable[str]) -> str:
    bases: dict[str, int] = {}
    for n in names:
        b = n.split("[", 1)[0]
        bases[b] = bases.get(b, 0) + 1
    return ", ".join(b if n == 1 and b in names else f"{b}[...]" for b, n in bases.items())


def apply_parameter_sets(sets: Sequence[ParameterSet], params: Any, component: str,
                         ) -> tuple[Any, dict[str, tuple[ParameterSet, Parameter]]]:
    """``params`` with the values of ``sets`` applied in order (a later set wins), and where
    each applied value came from (``{fmi_name: (set, parameter)}``).

    Checks each parameter's name, type and unit against the Params metadata and every value's
    range (``base.check_ranges``); cross-field rules are left to the component's constructor.
    """
    values = param_values(params)
    metas = param_meta(params)
    origin: dict[str, tuple[ParameterSet, Parameter]] = {}
    for pset in sets:
        for p in pset.parameters:
            meta = metas.get(p.name)
            if meta is None:
                raise InputFileError(pset.file, p.where + ".name", p.name,
                                     f"a parameter of {component}: " + _short_names(values))
            kind = meta.get("type", "Real")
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


def _article(kind: str) -> str:
    return f"an {kind}" if kind[0] in "AEIOU" else f"a {kind}"


# ---------------------------------------------------------------------------------------------
# generation


def _real(v: float) -> str:
    return repr(float(v))  # shortest form that reads back to the same double


def ssv_text(params: Any, name: str, description: str = "") -> str:
    """The .ssv document for ``params``: one ssv:Parameter per FMI name (Real with its unit,
    Integer), the units it uses with their SI base units, deterministic to the byte."""
    metas = param_meta(params)
    head = (f'<ssv:ParameterSet version="1.0" name={quoteattr(name)}\n'
            f'    xmlns:ssv="{SSV_NS}"\n    xmlns:ssc="{SSC_NS}"')
    if description:
        head += f"\n    description={quoteattr(description)}"
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<!-- Generated from the defaults of {type(params).__qualname__}; do not edit by "
             "hand: regenerate with `python -m quadfdi.orchestrator.ssv -w`. -->",
             head + ">", "  <ssv:Parameters>"]
    used: list[str] = []
    for fmi_name, value in param_values(params).items():
        meta = metas[fmi_name]
        kind, unit = meta.get("type", "Real"), meta.get("unit", "")
        if kind == "Integer":
            typed = f'<ssv:Integer value="{int(value)}"/>'
        elif kind == "Real":
            if unit and unit not in UNITS:
                raise ValueError(f"unit {unit!r} of {fmi_name} is not in ssv.UNITS: add its SI "
                                 "base units there")
            if unit and unit not in used:
                used.append(unit)
            typed = f'<ssv:Real value="{_real(value)}"' + (f" unit={quoteattr(unit)}"
                                                           if unit else "") + "/>"
        else:
            raise ValueError(f"type {kind!r} of {fmi_name} is not allowed: Real | Integer")
        doc = meta.get("doc", "")
        desc = f" description={quoteattr(doc)}" if doc else ""
        lines.append(f"    <ssv:Parameter name={quoteattr(fmi_name)}{desc}>{typed}"
                     "</ssv:Parameter>")
    lines.append("  </ssv:Parameters>")
    if used:
        lines.append("  <ssv:Units>")
        for unit in used:
            exps = UNITS[unit]
            attrs = "".join(f' {k}="{exps[k]}"' for k in _BASE_ORDER if k in exps)
            lines.append(f"    <ssc:Unit name={quoteattr(unit)}><ssc:BaseUnit{attrs}/></ssc:Unit>")
        lines.append("  </ssv:Units>")
    lines.append("</ssv:ParameterSet>")
    return "\n".join(lines) + "\n"


def _default_text(component: str, params: Any = None) -> str:
    from ..components import component_class

    cls = component_class(component)
    p = params if params is not None else cls.default_params()
    doc = (type(p).__doc__ or "").strip().splitlines()
    return ssv_text(p, Path(PARAMETER_SETS[component]).stem, doc[0].strip() if doc else "")


def write_parameter_set(component: str, params: Any = None, folder: str | Path = DEFAULT_DIR,
                        ) -> Path:
    """Write ``folder/PARAMETER_SETS[component]`` from ``params`` (default: the component's
    Params defaults); returns the path. The file is rewritten only when its text changes."""
    path = Path(folder) / PARAMETER_SETS[component]
    text = _default_text(component, params)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    return path


def write_all(folder: str | Path = DEFAULT_DIR) -> list[Path]:
    """Write every set of :data:`PARAMETER_SETS` from the defaults; returns the paths."""
    return [write_parameter_set(c, None, folder) for c in PARAMETER_SETS]


def stale_files(folder: str | Path = DEFAULT_DIR) -> list[Path]:
    """The sets in ``folder`` that are missing or differ from what :func:`write_all` writes."""
    out = []
    for c, name in PARAMETER_SETS.items():
        path = Path(folder) / name
        if not path.is_file() or path.read_text(encoding="utf-8") != _default_text(c):
            out.append(path)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadfdi.orchestrator.ssv [--write] [--dir DIR]``: 0 up to date (or written),
    1 some set differs from the Params defaults."""
    parser = argparse.ArgumentParser(prog="python -m quadfdi.orchestrator.ssv",
                                     description="Generate the .ssv parameter sets from the "
                                     "components' Params defaults, or check them.")
    parser.add_argument("-w", "--write", action="store_true",
                        help="write the files (default: check them)")
    parser.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                        help="system folder (default: the project's ssp/)")
    args = parser.parse_args(argv)
    if args.write:
        for path in write_all(args.dir):
            print(path)
        return 0
    stale = stale_files(args.dir)
    for path in stale:
        print(f"{path}: differs from the Params defaults (run with --write)", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
