"""The component interface shared by every model in ``components/``.

A component is plain Python: no FMI import. It has

* ``Params``, a frozen dataclass whose fields carry their unit, meaning and allowed range in the
  field metadata (see :func:`param`); tuple fields are vectors or row-major matrices and appear
  as structured FMI names ``name[i]`` / ``name[i,j]`` (1-based);
* ``INPUTS`` and ``OUTPUTS``, tuples of :class:`Var` with the FMI names, types and units;
* ``u`` and ``y``, plain lists holding the current input and output values in the order of
  ``INPUTS`` and ``OUTPUTS`` (plain lists of floats: the hot loop runs at 1 ms, see
  ``findings.md`` on small-array numpy).

Call order (the same as the FMI 2.0 co-simulation life cycle the wrappers map onto)::

    c = Component(params)        # validates params, allocates state
    c.u[i] = ...                 # start values, optional
    c.reset()                    # initial state; outputs valid for the inputs at t = 0
    c.update_outputs()           # may be called repeatedly while inputs settle (initialization)
    loop:
        c.u[i] = ...             # inputs at t
        c.step(t, dt)            # advance from t to t + dt; outputs now belong to t + dt
        ... = c.y[j]
    s = c.get_state(); c.set_state(s)   # whole internal state, JSON-serializable

``step`` never changes ``u``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, NamedTuple

__all__ = [
    "Var",
    "param",
    "ParameterError",
    "InputError",
    "Component",
    "vector",
    "param_names",
    "param_values",
    "param_meta",
    "with_values",
    "check_ranges",
]


class ParameterError(ValueError):
    """A parameter value outside what is allowed; the message names it, the value and the range."""

    def __init__(self, name: str, value: Any, allowed: str, component: str = ""):
        where = f"{component}.{name}" if component else name
        super().__init__(f"parameter {where} = {value!r} is not allowed: {allowed}")
        self.name = name
        self.value = value
        self.allowed = allowed


class InputError(ValueError):
    """A non-finite or out-of-range input value."""

    def __init__(self, name: str, value: Any, allowed: str, component: str = ""):
        where = f"{component}.{name}" if component else name
        super().__init__(f"input {where} = {value!r} is not allowed: {allowed}")
        self.name = name
        self.value = value
        self.allowed = allowed


class Var(NamedTuple):
    """One input or output: FMI name, unit ('' for none), description, type ('Real'|'Integer'),
    start value and, for an input, the closed range [lo, hi] it must lie in."""

    name: str
    unit: str
    description: str
    type: str = "Real"
    start: float = 0.0
    lo: float = -math.inf
    hi: float = math.inf


def vector(base: str, n: int, unit: str, description: str, type: str = "Real",
           start: float | tuple = 0.0, lo: float = -math.inf,
           hi: float = math.inf) -> tuple[Var, ...]:
    """``base[1]`` .. ``base[n]`` with a shared unit; ``description`` may contain ``{i}``."""
    starts = start if isinstance(start, tuple) else (start,) * n
    return tuple(Var(f"{base}[{i}]", unit, description.format(i=i), type, starts[i - 1], lo, hi)
                 for i in range(1, n + 1))


def param(default: Any, unit: str, doc: str, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False, type: str = "Real", tunable: bool = False):
    """A parameter field: default, unit, meaning, allowed closed range [lo, hi] (lo open if
    ``lo_open``), FMI type, and whether it may change between steps (FMI ``tunable``)."""
    return field(default=default, metadata={
        "unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "type": type,
        "tunable": tunable})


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
    """``{fmi_name: metadata}`` (unit, doc, lo, hi, type, tunable, field) for every value."""
    out: dict[str, dict] = {}
    for f in dataclasses.fields(params):
        for n in _flat_names(f.name, getattr(params, f.name)):
            out[n] = dict(f.metadata, field=f.name)
    return out


def _split(fmi_name: str) -> tuple[str, tuple[int, ...]]:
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
        base, idx = _split(fmi_name)
        if base not in fields:
            raise KeyError(fmi_name)
        current = changes.get(base, getattr(params, base))
        shape = _shape(current)
        if not idx and shape and _shape(value) == shape:
            # a whole vector or matrix at once, e.g. {"L": ((...), ...)}
            kind = fields[base].metadata.get("type", "Real")
            if len(shape) == 1:
                changes[base] = tuple(_coerce(fmi_name, v, kind) for v in value)
            else:
                changes[base] = tuple(tuple(_coerce(fmi_name, v, kind) for v in row)
                                      for row in value)
            continue
        if len(idx) != len(shape) or any(not 1 <= i <= n for i, n in zip(idx, shape)):
            raise KeyError(fmi_name)
        kind = fields[base].metadata.get("type", "Real")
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
            raise ParameterError(name, value, _range_text(lo, hi, lo_open), component)
        if hi is not None and value > hi:
            raise ParameterError(name, value, _range_text(lo, hi, lo_open), component)


def _range_text(lo, hi, lo_open) -> str:
    left = "(" if lo_open else "["
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"within {left}{lo_s}, {hi_s}]"


class Component:
    """Base of every component: holds params, ``u`` and ``y``; see the module docstring."""

    NAME = "component"
    INPUTS: tuple[Var, ...] = ()
    OUTPUTS: tuple[Var, ...] = ()

    def __init__(self, params: Any = None):
        self.params = params if params is not None else self.default_params()
        check_ranges(self.params, self.NAME)
        self.validate(self.params)
        self.u = [v.start for v in self.INPUTS]
        self.y = [v.start for v in self.OUTPUTS]

    @classmethod
    def default_params(cls) -> Any:  # pragma: no cover - overridden
        raise NotImplementedError

    def validate(self, p: Any) -> None:
        """Cross-field checks beyond the per-field ranges; raise :class:`ParameterError`."""

    def reset(self) -> None:
        raise NotImplementedError

    def update_outputs(self) -> None:
        """Recompute outputs that depend directly on inputs without advancing time."""

    def step(self, t: float, dt: float) -> None:
        raise NotImplementedError

    def get_state(self) -> dict:
        raise NotImplementedError

    def set_state(self, state: dict) -> None:
        raise NotImplementedError

    def check_inputs(self) -> None:
        """Raise :class:`InputError` for a non-finite input or one outside its range."""
        for var, value in zip(self.INPUTS, self.u):
            if not math.isfinite(value):
                raise InputError(var.name, value, "a finite number", self.NAME)
            if not var.lo <= value <= var.hi:
                raise InputError(var.name, value, f"within [{var.lo:g}, {var.hi:g}]", self.NAME)

    # convenience for tests and the in-process engine
    @classmethod
    def input_index(cls) -> dict[str, int]:
        return {v.name: i for i, v in enumerate(cls.INPUTS)}

    @classmethod
    def output_index(cls) -> dict[str, int]:
        return {v.name: i for i, v in enumerate(cls.OUTPUTS)}

    def set(self, name: str, value: float) -> None:
        self.u[self.input_index()[name]] = value

    def get(self, name: str) -> float:
        return self.y[self.output_index()[name]]
