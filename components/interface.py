"""The component interface shared by every model in ``components/``.

A component is plain Python: no FMI import. Its module has the model's dynamics as pure
functions of state, input and parameters, and a thin stateful shell, a subclass of
:class:`Component`, with

* ``Params``, a frozen dataclass whose fields carry their unit, meaning and allowed range
  (:func:`.params.param`), returned by ``default_params()``;
* ``INPUTS`` and ``OUTPUTS``, tuples of :class:`Var` with the FMI names, types and units, and the
  index constants :func:`layout` generates from them (``IN.fault``, ``OUT.alpha_hat``);
* ``u`` and ``y``, plain lists holding the current input and output values in the order of
  ``INPUTS`` and ``OUTPUTS`` (plain lists of floats: the hot loop runs at a 1 ms step, where
  small-array numpy costs more than the arithmetic).

Call order (the FMI 2.0 co-simulation life cycle; :mod:`.instance` drives it for both the
in-process engine and the FMUs)::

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

import math
from types import SimpleNamespace
from typing import Any, NamedTuple, Sequence

from .errors import InputError
from .params import check_ranges

__all__ = ["Var", "vector", "layout", "Component"]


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


def vector(base: str, n: int, unit: str | Sequence[str], description: str, type: str = "Real",
           start: float | tuple = 0.0, lo: float = -math.inf,
           hi: float = math.inf) -> tuple[Var, ...]:
    """``base[1]`` .. ``base[n]``; ``unit`` is shared or given per element, ``description``
    may contain ``{i}``."""
    starts = start if isinstance(start, tuple) else (start,) * n
    units = (unit,) * n if isinstance(unit, str) else tuple(unit)
    return tuple(Var(f"{base}[{i}]", units[i - 1], description.format(i=i), type,
                     starts[i - 1], lo, hi) for i in range(1, n + 1))


def layout(variables: Sequence[Var]) -> SimpleNamespace:
    """Index constants of a variable list: for each name (a vector by its base name) the
    position of its first element, e.g. ``layout(INPUTS).fault == 22``; ``n`` is the count."""
    first: dict[str, int] = {}
    for i, v in enumerate(variables):
        first.setdefault(v.name.split("[", 1)[0], i)
    return SimpleNamespace(n=len(variables), **first)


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
        """Cross-field checks beyond the per-field ranges; raise ``ParameterError``."""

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
        """Raise :class:`.errors.InputError` for a non-finite input or one outside its range."""
        for var, value in zip(self.INPUTS, self.u):
            if not math.isfinite(value):
                raise InputError(var.name, value, "a finite number", self.NAME)
            if not var.lo <= value <= var.hi:
                raise InputError(var.name, value, f"within [{var.lo:g}, {var.hi:g}]", self.NAME)

    # by name, for tests and tools (the hot loop uses the index constants)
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
