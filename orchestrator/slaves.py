"""The slave interface the master drives, and the in-process slave around a component.

Call order (the FMI 2.0 co-simulation life cycle, as in libcosim's ``slave.hpp``)::

    s = SomeSlave(name, ...)            # instantiate
    s.setup(start, stop)                # experiment times, s
    s.set_parameters({fmi_name: v})     # optional, any number of times, before initialization
    s.enter_initialization()            # initial state from the parameters
    loop:                               # the master settles the connected values
        s.set_inputs(indices, values)
        ... = s.get_outputs(indices)    # outputs computed from the inputs set so far
    s.exit_initialization()
    loop k = 0 .. N-1:
        s.set_inputs(indices, values)   # inputs at t_k
        s.do_step(t_k, dt)              # advance from t_k to t_k + dt
        ... = s.get_all_outputs()       # outputs at t_k + dt
    s.terminate()                       # also after a failure; must not raise

Variables are addressed by index into ``input_names`` / ``output_names`` (0-based, the order of
the component's INPUTS / OUTPUTS, or of an FMU's value references). The master resolves names to
indices once, so per step it only passes index lists and value lists; an FMU slave maps them to
``fmi2SetReal``/``fmi2SetInteger`` batches (``input_types`` says which). ``get_all_outputs``
returns a new list on every call; the caller may keep it.
"""
from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, Sequence

from ..components.base import Component, with_values

__all__ = ["Slave", "InProcessSlave"]


class Slave(ABC):
    """One simulation unit the master steps; see the module docstring for the call order."""

    name: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_types: tuple[str, ...]   # 'Real' | 'Integer' per input
    output_types: tuple[str, ...]
    input_starts: tuple[Any, ...]  # start value of each input: an unconnected input keeps it

    @abstractmethod
    def setup(self, start: float, stop: float) -> None: ...

    @abstractmethod
    def set_parameters(self, values: dict[str, Any]) -> None: ...

    @abstractmethod
    def enter_initialization(self) -> None: ...

    @abstractmethod
    def exit_initialization(self) -> None: ...

    @abstractmethod
    def set_inputs(self, indices: Sequence[int], values: Sequence[Any]) -> None: ...

    @abstractmethod
    def get_outputs(self, indices: Sequence[int]) -> list: ...

    @abstractmethod
    def get_all_outputs(self) -> list: ...

    @abstractmethod
    def do_step(self, t: float, dt: float) -> None: ...

    @abstractmethod
    def terminate(self) -> None: ...


class InProcessSlave(Slave):
    """A component object (``components/base.py``) run in this process.

    ``parameters`` is a Params instance or ``{fmi_name: value}`` applied to the class's default
    Params with ``with_values``. ``enter_initialization`` calls ``reset()``; while initializing,
    ``get_outputs`` calls ``update_outputs()`` first if inputs changed since the last call.
    """

    def __init__(self, name: str, component_class: type[Component],
                 parameters: Any = None):
        self.name = name
        self.component_class = component_class
        if parameters is None or isinstance(parameters, dict):
            params = with_values(component_class.default_params(), parameters or {})
        elif dataclasses.is_dataclass(parameters):
            params = parameters
        else:
            raise TypeError(f"slave {name!r}: parameters must be a Params instance or a dict, "
                            f"not {type(parameters).__name__}")
        self.component = component_class(params)
        self.input_names = tuple(v.name for v in component_class.INPUTS)
        self.output_names = tuple(v.name for v in component_class.OUTPUTS)
        self.input_types = tuple(v.type for v in component_class.INPUTS)
        self.output_types = tuple(v.type for v in component_class.OUTPUTS)
        self.input_starts = tuple(self.component.u)
        self._initializing = False
        self._initialized = False
        self._dirty = False
        self.start = 0.0
        self.stop: float | None = None

    def __repr__(self) -> str:
        return f"InProcessSlave({self.name!r}, {self.component_class.__name__})"

    def setup(self, start: float, stop: float) -> None:
        self.start, self.stop = start, stop

    def set_parameters(self, values: dict[str, Any]) -> None:
        if self._initializing or self._initialized:
            raise RuntimeError(f"slave {self.name!r}: parameters can only be set before "
                               "initialization")
        u = list(self.component.u)
        self.component = self.component_class(with_values(self.component.params, values))
        self.component.u = u

    def enter_initialization(self) -> None:
        self._initializing = True
        self.component.reset()
        self._dirty = False

    def exit_initialization(self) -> None:
        if self._dirty:
            self.component.update_outputs()
            self._dirty = False
        self._initializing = False
        self._initialized = True

    def set_inputs(self, indices: Sequence[int], values: Sequence[Any]) -> None:
        u = self.component.u
        for i, v in zip(indices, values):
            u[i] = v
        if self._initializing:
            self._dirty = True

    def get_outputs(self, indices: Sequence[int]) -> list:
        if self._dirty:
            self.component.update_outputs()
            self._dirty = False
        y = self.component.y
        return [y[i] for i in indices]

    def get_all_outputs(self) -> list:
        if self._dirty:
            self.component.update_outputs()
            self._dirty = False
        return list(self.component.y)

    def do_step(self, t: float, dt: float) -> None:
        """Refuses non-finite and out-of-range inputs (as the FMUs do), then steps."""
        self.component.check_inputs()
        self.component.step(t, dt)

    def terminate(self) -> None:
        self._initialized = False
