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

Dependencies. Outputs change only in ``step`` (and ``reset``): at a communication point no
output depends on an input set since (no direct feedthrough while stepping, as
:class:`.instance.Instance` drives it). In initialization ``reset()`` and ``update_outputs()``
compute them from the parameters and the inputs; ``INITIAL_DEPENDENCIES`` declares on which
(:func:`initial_dependencies` resolves it; the FMUs' ``ModelStructure/InitialUnknowns`` are
written from it, and a test perturbs every input and parameter to check it)::

    INITIAL_DEPENDENCIES = {
        "eta[i]": ("eta0[i]",),                  # element i on element i
        "thrust": ("alpha[i]", "m_body", "g"),   # every element; a base name: all its elements
        "omega[1]": ("eta0[2]", "eta_dot0"),     # one element
        "*": (),                                 # every other output: on nothing
    }

A key is an output's name, ``base[i]`` or ``base`` (every element of a vector), or ``"*"``; a
value lists inputs and parameters by name, ``base[i]`` (the element of the output's index),
``base`` (all elements), or ``"*"`` (every input and parameter). ``None`` (the default)
declares nothing: every output then depends on everything, the FMI default.
"""
from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, Mapping, NamedTuple, Sequence

from .errors import InputError
from .params import check_ranges, param_names, split_name

__all__ = ["Var", "vector", "layout", "Component", "initial_dependencies"]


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
    #: in initialization, what each output depends on (see the module docstring); None: all
    INITIAL_DEPENDENCIES: Mapping[str, Sequence[str]] | None = None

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
        # every step: one sum says all inputs are finite (a nan or an infinity makes it
        # non-finite; only an overflow of finite values takes the full check for nothing), and
        # only the inputs with a finite bound are compared
        u = self.u
        cls = type(self)
        bounded = cls.__dict__.get("_bounded_inputs")
        if bounded is None or bounded[0] is not cls.INPUTS:
            bounded = cls._bounded_inputs = (cls.INPUTS, tuple(
                (i, v.lo, v.hi) for i, v in enumerate(cls.INPUTS)
                if v.lo != -math.inf or v.hi != math.inf))
        try:
            fine = math.isfinite(sum(u))
        except TypeError:
            fine = False
        if fine:
            for i, lo, hi in bounded[1]:
                if not lo <= u[i] <= hi:
                    break
            else:
                return
        for var, value in zip(self.INPUTS, u):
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


def initial_dependencies(cls: type) -> dict[str, tuple[str, ...] | None]:
    """``{output: (inputs and parameters it depends on in initialization)}`` from
    ``cls.INITIAL_DEPENDENCIES``, by FMI name, inputs first, each in declaration order; None for
    every output when the class declares nothing.

    Raises ``ValueError`` naming the class and the entry for an output the declaration does not
    cover, or a name that is neither an input nor a parameter of the class.
    """
    decl = cls.INITIAL_DEPENDENCIES
    outputs = [v.name for v in cls.OUTPUTS]
    if decl is None:
        return {o: None for o in outputs}
    knowns = [v.name for v in cls.INPUTS] + param_names(cls.default_params())
    by_base: dict[str, list[str]] = {}
    for k in knowns:
        by_base.setdefault(k.split("[", 1)[0], []).append(k)
    where = f"{cls.__name__}.INITIAL_DEPENDENCIES"
    for key in decl:
        base = key[:-3] if key.endswith("[i]") else key.split("[", 1)[0]
        if key != "*" and key not in outputs and not any(
                o.split("[", 1)[0] == base for o in outputs):
            raise ValueError(f"{where}: {key!r} is not an output of {cls.__name__}")
    out: dict[str, tuple[str, ...] | None] = {}
    for o in outputs:
        base, idx = split_name(o)
        for key in (o, f"{base}[i]" if len(idx) == 1 else None, base if idx else None, "*"):
            if key is not None and key in decl:
                break
        else:
            raise ValueError(f"{where} does not say what output {o} depends on")
        found: set[str] = set()
        for pattern in decl[key]:
            if pattern == "*":
                names = knowns
            elif pattern.endswith("[i]"):
                if not key.endswith("[i]"):
                    raise ValueError(f"{where}[{key!r}]: {pattern!r} needs an output key "
                                     "with [i]")
                names = [f"{pattern[:-3]}[{idx[0]}]"]
            elif pattern in knowns:
                names = [pattern]
            else:
                names = by_base.get(pattern, [])
            if not names or any(n not in knowns for n in names):
                raise ValueError(f"{where}[{key!r}]: {pattern!r} is not an input or a "
                                 f"parameter of {cls.__name__}")
            found.update(names)
        out[o] = tuple(k for k in knowns if k in found)
    return out
