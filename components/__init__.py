"""The models: plain-Python components with the interface of :mod:`.interface`.

The registry below names every component once. A component is added by writing its module (a
Params dataclass, ``INPUTS``/``OUTPUTS``, pure dynamics functions and a :class:`.interface.Component`
shell) and one line here; the FMUs (``quadfdi build``), the Makefile, the generated parameter
sets (``quadfdi params``) and the command line follow from it.

``REGISTRY`` maps a component name (the stem of an SSD component's source, ``resources/plant.fmu``
-> ``plant``) to its class. It imports a component's module only when the class is first asked
for, so importing this package stays cheap.
"""
from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping

from .errors import InputError, ParameterError, QuadfdiError

__all__ = ["REGISTRY", "component_class", "component_names", "parameter_set_file",
           "QuadfdiError", "ParameterError", "InputError"]

# name -> (module inside this package, class name, parameter set file in ssp/: for a component
# with named profiles, its default profile's file <name>_<profile>.ssv)
_WHERE = {
    "plant": ("plant", "Plant", "airframe.ssv"),
    "sensors": ("sensors", "Sensors", "sensors_mocap.ssv"),
    "controller": ("controller", "Controller", "controller_mocap.ssv"),
    "detector": ("detector", "FaultDetector", "detector_mocap.ssv"),
    "trajectory": ("trajectory", "Trajectory", "trajectory.ssv"),
    "wind": ("wind", "Wind", "wind.ssv"),
}


def component_names() -> tuple[str, ...]:
    """The registered component names, in the order of the system (SSD)."""
    return tuple(_WHERE)


def _entry(name: str) -> tuple[str, str, str]:
    try:
        return _WHERE[name]
    except KeyError:
        raise KeyError(f"no component named {name!r}; known: {', '.join(_WHERE)}") from None


def component_class(name: str) -> type:
    """The component class registered as ``name``, importing its module on first use.

    Raises ``KeyError`` (naming the known components) for an unknown name; ``ImportError`` from
    the module itself when it cannot be imported.
    """
    module, cls, _ = _entry(name)
    return getattr(importlib.import_module(f"{__name__}.{module}"), cls)


def parameter_set_file(name: str) -> str:
    """The file name of the parameter set generated for ``name`` (``airframe.ssv``)."""
    return _entry(name)[2]


class _LazyRegistry(Mapping):
    """``{name: class}`` whose values are imported on access."""

    def __getitem__(self, name: str) -> type:
        return component_class(name)

    def __iter__(self) -> Iterator[str]:
        return iter(_WHERE)

    def __len__(self) -> int:
        return len(_WHERE)

    def __repr__(self) -> str:
        return f"REGISTRY({', '.join(_WHERE)})"


REGISTRY: Mapping[str, type] = _LazyRegistry()
