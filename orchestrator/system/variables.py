"""What a system element offers: its variables, from a component class or from an FMU's
``modelDescription.xml``, in one table that the SSD, parameter-set and scenario checks read.

A :class:`VariableTable` maps FMI names to :class:`Variable` (causality, variability, FMI type,
unit, declared ``min``/``max``, start value, enumeration items). :meth:`VariableTable.of_component`
builds it from a component's ``INPUTS``/``OUTPUTS`` and Params (the same metadata the project's
FMUs carry in their model descriptions); :meth:`VariableTable.of_fmu` from any FMI 2.0 FMU's
model description (``fmpy.read_model_description``; a ``declaredType``'s unit, ``min``, ``max``
and items fill in what the variable does not give). :func:`check_value` checks one value against
a variable: its type (Real, Integer, Boolean, String, Enumeration), and for numbers the declared
range; it returns the value in the form the slaves pass on (float, int, bool, str; an
Enumeration as its integer value, also when given by item name).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from ...components.params import is_number, names_text, param_meta, param_values, range_text
from ..errors import InputFileError

__all__ = ["FMI_TYPES", "NUMERIC_TYPES", "Variable", "VariableTable", "check_value",
           "kind_text", "project_component"]

#: the FMI 2.0 variable types
FMI_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: the types a ``bias`` can add to
NUMERIC_TYPES = ("Real", "Integer")
_INT32 = (-2**31, 2**31 - 1)


@dataclass(frozen=True)
class Variable:
    """One FMI variable: name, causality (input, output, parameter, calculatedParameter, local,
    independent), variability (constant, fixed, tunable, discrete, continuous), type (one of
    :data:`FMI_TYPES`), unit ('' for none), declared range (None where open; ``lo_open`` for a
    Params range that excludes its lower end), start value (None if none), enumeration items
    ``((name, value), ...)``, value reference (None for a component class's variable)."""

    name: str
    causality: str
    variability: str
    type: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    start: Any = None
    items: tuple = ()
    value_reference: int | None = None
    lo_open: bool = False

    @property
    def settable(self) -> bool:
        """May be given a value before initialization (an SSP parameter set, a scenario's
        ``parameters``): a parameter that is not constant, or an input."""
        return (self.causality == "parameter" and self.variability in ("fixed", "tunable")) or \
            self.causality == "input"

    def range_text(self) -> str:
        return range_text(self.min, self.max, self.lo_open)


@dataclass(frozen=True)
class VariableTable:
    """The variables of one element, by FMI name, and where they were read (``label``: the
    component class, or the FMU file's model description). ``component`` is the registered
    component name for the project's own components, None for any other FMU."""

    label: str
    variables: dict = field(default_factory=dict)
    component: str | None = None
    path: Path | None = None  # the FMU the table was read from (None for a class)

    def get(self, name: str) -> Variable | None:
        return self.variables.get(name)

    def of_causality(self, *causalities: str) -> dict[str, Variable]:
        return {n: v for n, v in self.variables.items() if v.causality in causalities}

    @property
    def inputs(self) -> dict[str, Variable]:
        return self.of_causality("input")

    @property
    def outputs(self) -> dict[str, Variable]:
        return self.of_causality("output")

    @property
    def settable(self) -> dict[str, Variable]:
        return {n: v for n, v in self.variables.items() if v.settable}

    @classmethod
    def of_component(cls, component_class: type, params: Any = None,
                     component: str | None = None) -> "VariableTable":
        """The table of a component class (``INPUTS``, ``OUTPUTS``, the fields of ``params``,
        default its ``default_params()``)."""
        out: dict[str, Variable] = {}
        for causality, vs in (("input", component_class.INPUTS),
                              ("output", component_class.OUTPUTS)):
            for v in vs:
                out[v.name] = Variable(
                    v.name, causality, "continuous" if v.type == "Real" else "discrete", v.type,
                    v.unit, None if v.lo == -math.inf else v.lo,
                    None if v.hi == math.inf else v.hi, v.start)
        try:
            p = params if params is not None else component_class.default_params()
        except NotImplementedError:
            p = None
        if p is not None:
            metas = param_meta(p)
            for name, value in param_values(p).items():
                m = metas[name]
                out[name] = Variable(name, "parameter", "tunable" if m.get("tunable") else "fixed",
                                     m.get("type", "Real"), m.get("unit", ""), m.get("lo"),
                                     m.get("hi"), value, lo_open=bool(m.get("lo_open")))
        return cls(component_class.__name__, out, component)

    @classmethod
    def of_fmu(cls, path: str | Path, label: str | None = None) -> "VariableTable":
        """The table of the FMU at ``path`` from its ``modelDescription.xml``; InputFileError
        (naming ``label``, default the path) for a file that is no FMI 2.0 co-simulation FMU."""
        from fmpy import read_model_description

        path = Path(path)
        where = label or str(path)
        try:
            md = read_model_description(str(path))
        except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions for bad files
            raise InputFileError(where, "modelDescription.xml", path.name,
                                 f"an FMU with a readable model description ({_one(e)})") from None
        return cls.of_model_description(md, path, where)

    @classmethod
    def of_model_description(cls, md: Any, path: str | Path,
                             where: str | None = None) -> "VariableTable":
        """The table of an FMU's model description ``md`` (fmpy's ``ModelDescription``) read
        from ``path``."""
        path = Path(path)
        where = where or str(path)
        if md.fmiVersion != "2.0":
            raise InputFileError(where, "modelDescription.xml fmiVersion", md.fmiVersion,
                                 "2.0 (FMI 2.0)")
        if md.coSimulation is None:
            raise InputFileError(where, "modelDescription.xml", "no CoSimulation element",
                                 "an FMI 2.0 co-simulation FMU")
        out: dict[str, Variable] = {}
        for v in md.modelVariables:
            if v.type not in FMI_TYPES:
                continue
            dt = v.declaredType
            unit = v.unit or (dt.unit if dt is not None else None) or ""
            lo = v.min if v.min is not None else (dt.min if dt is not None else None)
            hi = v.max if v.max is not None else (dt.max if dt is not None else None)
            items = tuple((it.name, int(it.value)) for it in (dt.items if dt is not None else ()))
            out[v.name] = Variable(v.name, v.causality or "local", v.variability or "continuous",
                                   v.type, unit if v.type == "Real" else "",
                                   _number(lo), _number(hi), _start(v.type, v.start), items,
                                   v.valueReference)
        return cls(f"{path.name} (modelDescription.xml)", out, None, path)


def _one(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _number(text) -> float | None:
    if text is None:
        return None
    try:
        x = float(text)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _start(kind: str, text) -> Any:
    """A start attribute in the slaves' form (None when absent or unreadable)."""
    if text is None:
        return None
    try:
        if kind == "Real":
            return float(text)
        if kind in ("Integer", "Enumeration"):
            return int(float(text))
    except (TypeError, ValueError):
        return None
    if kind == "Boolean":
        return str(text).strip() in ("true", "1")
    return str(text)


def kind_text(kind: str) -> str:
    """``a Real``, ``an Integer``, ..."""
    return f"an {kind}" if kind[0] in "AEIOU" else f"a {kind}"


def check_value(var: Variable, value: Any, where: str) -> tuple[Any, str | None]:
    """``(value in the slaves' form, None)``, or ``(None, what is allowed)`` when ``value`` does
    not fit ``var`` (``where`` names it in that text, e.g. ``plant.alpha[2]``)."""
    kind = var.type
    if kind == "Real":
        if not is_number(value) or not math.isfinite(value):
            return None, f"a finite number ({where} is a Real)"
        value = float(value)
    elif kind == "Integer":
        if not is_number(value) or not float(value).is_integer() or \
                not _INT32[0] <= value <= _INT32[1]:
            return None, f"an integer ({where} is an Integer)"
        value = int(value)
    elif kind == "Boolean":
        if not isinstance(value, bool):
            return None, f"true or false ({where} is a Boolean)"
        return value, None
    elif kind == "String":
        if not isinstance(value, str) or "\x00" in value:
            return None, f"a string ({where} is a String)"
        return value, None
    elif kind == "Enumeration":
        names = {n: v for n, v in var.items}
        if isinstance(value, str) and value in names:
            value = names[value]
        elif not (is_number(value) and float(value).is_integer()):
            return None, f"an item of {where}: {_items_text(var.items)}"
        value = int(value)
        if var.items and value not in names.values():
            return None, f"an item of {where}: {_items_text(var.items)}"
    else:  # pragma: no cover - tables hold FMI_TYPES only
        return None, f"a value of a supported type ({where} is {kind})"
    lo, hi = var.min, var.max
    if (lo is not None and (value < lo or (var.lo_open and value == lo))) or \
            (hi is not None and value > hi):
        return None, f"{var.range_text()} ({where})"
    return value, None


def _items_text(items: Iterable[tuple]) -> str:
    return ", ".join(f"{n} ({v})" for n, v in items) or "none declared"



def project_component(path: str | Path) -> str | None:
    """The registered component an FMU was built from by this project (``quadfdi build``
    writes ``resources/quadfdi_fmu.json`` naming it, with the guid of the model description),
    or None for any other FMU."""
    import json
    import zipfile

    from lxml import etree

    try:
        with zipfile.ZipFile(path) as z:
            names = json.loads(z.read("resources/quadfdi_fmu.json"))
            guid = etree.fromstring(z.read("modelDescription.xml"),
                                    etree.XMLParser(resolve_entities=False,
                                                    no_network=True)).get("guid")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None
    if not isinstance(names, dict) or names.get("guid") != guid:
        return None
    component = names.get("component")
    return component if isinstance(component, str) else None
