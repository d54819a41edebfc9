"""The slave interface the master drives (libcosim's ``slave.hpp``, in Python).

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

from abc import ABC, abstractmethod
from typing import Any, Sequence

__all__ = ["Slave"]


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
