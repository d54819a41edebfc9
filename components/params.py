"""Parameters: a frozen dataclass per component whose fields carry unit, meaning and range.

:func:`param` declares a field; tuple fields are vectors or row-major matrices and appear as
structured FMI names ``name[i]`` / ``name[i,j]`` (1-based). The same names are used in the
dataclass, the FMU variables and the SSP ``.ssv`` files:

* :func:`param_names`, :func:`param_values`, :func:`param_meta` flatten a Params instance;
* :func:`with_values` replaces values given by FMI name;
* :func:`check_ranges` validates every value against its field's range.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, Iterable

from .errors import ParameterError

__all__ = ["param", "is_number", "param_names", "param_values", "param_meta", "with_values",
           "check_ranges", "range_text", "names_text", "split_name"]


def param(default: Any, unit: str | tuple, doc: str, lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, type: str = "Real",
          tunable: bool = False):
    """A parameter field: default, unit, meaning, allowed closed range [lo, hi] (lo open if
    ``lo_open``), FMI type, and whether it may change between steps (FMI ``tunable``).

    ``unit`` is one unit for every element, or, for a vector or matrix whose elements differ (a
    gain from one state to another), a tuple of the value's shape holding each element's unit.
    """
    return field(default=default, metadata={
        "unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "type": type,
        "tunable": tunable})


def is_number(v: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _shape(value: Any) -> tuple[int, ...]:
    if isinstance(value, tuple):
        if value and isinstance(value[0], tuple):
            return (len(value), len(value[0]))
        return (len(value),)
    return ()


def _flat_names(name: str, value: Any) -> list[str]:
    shape = _shape(value)
    if shape == ():
        return [name]
    if len(shape) == 1:
        return [f"{name}[{i}]" for i in range(1, shape[0] + 1)]
    return [f"{name}[{i},{j}]" for i in range(1, shape[0] + 1) for j in range(1, shape[1] + 1)]


def _flat_values(value: Any) -> list[Any]:
    shape = _shape(value)
    if shape == ():
        return [value]
    if len(shape) == 1:
        return list(value)
    return [v for row in value for v in row]


def param_names(params: Any) -> list[str]:
    """The FMI names of every parameter value, in field order."""
    out: list[str] = []
    for f in dataclasses.fields(params):
        out.extend(_flat_names(f.name, getattr(params, f.name)))
    return out


def param_values(params: Any) -> dict[str, Any]:
    """``{fmi_name: value}`` for every parameter value."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        out.update(zip(_flat_names(f.name, v), _flat_values(v)))
    return out


def param_meta(params: Any) -> dict[str, dict]:
    """``{fmi_name: metadata}`` (unit, doc, lo, hi, type, tunable, field) for every value; the
    unit is the element's own where the field gives one per element."""
    out: dict[str, dict] = {}
    for f in dataclasses.fields(params):
        names = _flat_names(f.name, getattr(params, f.name))
        unit = f.metadata.get("unit", "")
        units = _flat_values(unit) if isinstance(unit, tuple) else [unit] * len(names)
        if len(units) != len(names) or _shape(unit) not in ((), _shape(getattr(params, f.name))):
            raise ValueError(f"parameter {f.name}: {len(units)} units for {len(names)} values "
                             "(one unit, or one per element in the value's shape)")
        for n, u in zip(names, units):
            out[n] = dict(f.metadata, field=f.name, unit=u)
    return out


def split_name(fmi_name: str) -> tuple[str, tuple[int, ...]]:
    """``"L[3,7]"`` -> ``("L", (3, 7))``; ``KeyError`` for a malformed name."""
    if "[" not in fmi_name:
        return fmi_name, ()
    base, rest = fmi_name.split("[", 1)
    if not rest.endswith("]"):
        raise KeyError(fmi_name)
    try:
        idx = tuple(int(p) for p in rest[:-1].split(","))
    except ValueError:
        raise KeyError(fmi_name) from None
    return base, idx


def with_values(params: Any, values: dict[str, Any]) -> Any:
    """A copy of ``params`` with the given FMI-named values replaced and converted to the field's
    type; ranges are checked when a component is built from it (:func:`check_ranges`).

    Raises ``KeyError`` for an unknown name and :class:`ParameterError` for a value of the wrong
    type.
    """
    fields = {f.name: f for f in dataclasses.fields(params)}
    changes: dict[str, Any] = {}
    for fmi_name, value in values.items():
        base, idx = split_name(fmi_name)
        if base not in fields:
            raise KeyError(fmi_name)
        current = changes.get(base, getattr(params, base))
        shape = _shape(current)
        kind = fields[base].metadata.get("type", "Real")
        if not idx and shape and _shape(value) == shape:
            # a whole vector or matrix at once, e.g. {"L": ((...), ...)}
            if len(shape) == 1:
                changes[base] = tuple(_coerce(fmi_name, v, kind) for v in value)
            else:
                changes[base] = tuple(tuple(_coerce(fmi_name, v, kind) for v in row)
                                      for row in value)
            continue
        if len(idx) != len(shape) or any(not 1 <= i <= n for i, n in zip(idx, shape)):
            raise KeyError(fmi_name)
        value = _coerce(fmi_name, value, kind)
        if shape == ():
            changes[base] = value
        elif len(shape) == 1:
            lst = list(current)
            lst[idx[0] - 1] = value
            changes[base] = tuple(lst)
        else:
            rows = [list(r) for r in current]
            rows[idx[0] - 1][idx[1] - 1] = value
            changes[base] = tuple(tuple(r) for r in rows)
    return dataclasses.replace(params, **changes)


def _coerce(name: str, value: Any, kind: str) -> Any:
    if isinstance(value, bool):
        value = int(value)
    if kind == "Integer":
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int):
            raise ParameterError(name, value, "an integer")
        return value
    if not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a real number")
    return float(value)


def check_ranges(params: Any, component: str = "") -> None:
    """Validate every value against its field's range; raise :class:`ParameterError`."""
    metas = param_meta(params)
    for name, value in param_values(params).items():
        meta = metas[name]
        lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open")
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(name, value, "a finite number", component)
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise ParameterError(name, value, range_text(lo, hi, lo_open), component)
        if hi is not None and value > hi:
            raise ParameterError(name, value, range_text(lo, hi, lo_open), component)


def range_text(lo: float | None, hi: float | None, lo_open: bool = False) -> str:
    """``within (0, inf]`` for the range a value must lie in."""
    left = "(" if lo_open else "["
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"within {left}{lo_s}, {hi_s}]"


def names_text(names: Iterable[str]) -> str:
    """A short list of FMI names for a message: vectors collapse to ``base[1..n]``."""
    names = list(names)
    bases: dict[str, int] = {}
    for name in names:
        base = name.split("[", 1)[0]
        bases[base] = bases.get(base, 0) + 1
    return ", ".join(f"{b}[1..{n}]" if n > 1 or b not in names else b for b, n in bases.items())
