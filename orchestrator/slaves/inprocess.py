"""A component object run in this process, as a slave of the master.

The life cycle is :class:`..components.instance.Instance`'s, the same state machine the FMUs
run, so both engines initialize and step a component the same way.
"""
from __future__ import annotations

from typing import Any, Sequence

from ...components.instance import Instance
from .base import Slave

__all__ = ["InProcessSlave"]


class InProcessSlave(Slave):
    """The component class ``component_class`` as slave ``name``.

    ``parameters`` is a Params instance or ``{fmi_name: value}`` over the class's defaults.
    """

    def __init__(self, name: str, component_class: type, parameters: Any = None):
        self.name = name
        self.component_class = component_class
        if parameters is not None and not isinstance(parameters, dict) \
                and not hasattr(parameters, "__dataclass_fields__"):
            raise TypeError(f"slave {name!r}: parameters must be a Params instance or a dict, "
                            f"not {type(parameters).__name__}")
        self.instance = Instance(component_class, parameters)
        self.input_names = tuple(v.name for v in component_class.INPUTS)
        self.output_names = tuple(v.name for v in component_class.OUTPUTS)
        self.input_types = tuple(v.type for v in component_class.INPUTS)
        self.output_types = tuple(v.type for v in component_class.OUTPUTS)
        self.input_starts = tuple(self.instance.u)
        self.start = 0.0
        self.stop: float | None = None
        # the calls of every step are the Instance's own (one Python call fewer each, for the
        # same effect as the methods below, which say what they do)
        self.set_inputs = self.instance.set_inputs
        self.do_step = self.instance.do_step

    def __repr__(self) -> str:
        return f"InProcessSlave({self.name!r}, {self.component_class.__name__})"

    @property
    def component(self):
        """The component object (rebuilt when parameters change before initialization)."""
        return self.instance.component

    def setup(self, start: float, stop: float) -> None:
        self.start, self.stop = start, stop

    def set_parameters(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            if not self.instance.set_parameter(name, value):
                raise RuntimeError(f"slave {self.name!r}: parameter {name} is fixed; it can "
                                   "only be set before initialization")

    def enter_initialization(self) -> None:
        self.instance.enter_initialization()

    def exit_initialization(self) -> None:
        self.instance.exit_initialization()

    def set_inputs(self, indices: Sequence[int], values: Sequence[Any]) -> None:
        self.instance.set_inputs(indices, values)

    def get_outputs(self, indices: Sequence[int]) -> list:
        y = self.instance.outputs()
        return [y[i] for i in indices]

    def get_all_outputs(self) -> list:
        return list(self.instance.outputs())

    def do_step(self, t: float, dt: float) -> None:
        """Refuses non-finite and out-of-range inputs (as the FMUs do), then steps."""
        self.instance.do_step(t, dt)

    def terminate(self) -> None:
        pass
