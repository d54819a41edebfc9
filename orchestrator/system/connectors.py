"""SSD connectors against the variables behind them: a component class's, or an FMU's model
description's (:class:`.variables.VariableTable`)."""
from __future__ import annotations

from typing import Any, Mapping, NamedTuple

from .ssd import SystemStructure
from .variables import VariableTable

__all__ = ["ConnectorMismatch", "check_connectors"]


class ConnectorMismatch(NamedTuple):
    """A disagreement between an SSD connector and the variable behind it (a component
    class's, or an FMU's model description's)."""

    element: str
    connector: str
    aspect: str  # 'missing in <class or FMU>', 'missing in SSD', 'kind', 'type', 'unit'
    in_ssd: Any
    in_class: Any

    def __str__(self) -> str:
        return (f"{self.element}.{self.connector}: {self.aspect} "
                f"(SSD: {self.in_ssd!r}, component: {self.in_class!r})")


def check_connectors(system: SystemStructure, classes: Mapping[str, Any],
                     complete: bool = True) -> list[ConnectorMismatch]:
    """Compare every element's connectors with the variables behind it.

    ``classes`` maps element names to component classes or :class:`.variables.VariableTable`
    (an FMU's model description); elements without one are skipped. Each SSD input/output
    connector must be a variable of the same kind (causality), type and unit (where both
    declare one: a connector without a unit takes the variable's, a variable without one, as
    pythonfmu writes them, the connector's); with ``complete`` every input and output of the
    table must also have a connector. Returns the disagreements (empty when they agree).
    """
    out: list[ConnectorMismatch] = []
    for el in system.elements:
        table = classes.get(el.name)
        if table is None:
            continue
        if not isinstance(table, VariableTable):
            table = VariableTable.of_component(table)
        variables = table.of_causality("input", "output")
        for c in el.connectors:
            if c.kind not in ("input", "output"):
                continue
            var = table.get(c.name)
            if var is None:
                out.append(ConnectorMismatch(el.name, c.name, f"missing in {table.label}",
                                             c.kind, None))
                continue
            if var.causality != c.kind:
                out.append(ConnectorMismatch(el.name, c.name, "kind", c.kind, var.causality))
            if var.type != c.type:
                out.append(ConnectorMismatch(el.name, c.name, "type", c.type, var.type))
            elif var.type == "Real" and c.unit and var.unit and var.unit != c.unit:
                out.append(ConnectorMismatch(el.name, c.name, "unit", c.unit, var.unit))
        if complete:
            for name, var in variables.items():
                if el.connector(name) is None:
                    out.append(ConnectorMismatch(el.name, name, "missing in SSD", None,
                                                 var.causality))
    return out
