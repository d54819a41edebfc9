"""The models: plain-Python components with the interface of :mod:`.base`.

``REGISTRY`` maps a component name (the stem of an SSD component's source, ``resources/plant.fmu``
-> ``plant``) to its class. It imports a component's module only when the class is first asked
for, so a system can run before every module exists and importing this package stays cheap.
"""
from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping

__all__ = ["REGISTRY", "component_class", "component_names"]

# name -> (module inside this package, class name)
_WHERE = {
    "plant": ("plant", "Plant"),
    "controller": ("controller", "Controller"),
    "detector": ("detector", "FaultDetector"),
    "trajectory": ("trajectory", "Trajectory"),
    "wind": ("wind", "Wind"),
}


def component_names() -> tuple[str, ...]:
    """The registered component names."""
    return tuple(_WHERE)


def component_class(name: str) -> type:
    """The component class registered as ``name``, importing its module on first use.

    Raises ``KeyError`` (naming the known components) for an unknown name; ``ImportError`` from
    the module itself when it cannot be imported.
    """
    try:
        module, cls = _WHERE[name]
    except KeyError:
        raise KeyError(f"no component named {name!r}; known: {', '.join(_WHERE)}") from None
    return getattr(importlib.import_module(f"{__name__}.{module}"), cls)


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
