"""The summary of any system (``summary.json`` when the system is not the quadrotor): how the
run ended and, for each chosen output, statistics over every step."""
from __future__ import annotations

from typing import Any, Sequence

from ..master import Observer, RunInfo, RunResult
from .summary import finite_or_none, run_fields

__all__ = ["SignalSummary"]

_NUMERIC = ("Real", "Integer", "Enumeration")


class SignalSummary(Observer):
    """Statistics of ``variables`` (``slave.output`` names; default every output) over every
    step, t_0 included; ``result`` after ``finish``.

    Fields: ``status``, ``reason``, ``error``, ``stop_time``, ``steps`` as in
    :class:`.summary.Summary`; ``variables`` ``{name: {type, first, final, changes, ...}}``
    with ``min``, ``max``, ``mean`` (the mean over the steps) for Real, Integer and Enumeration
    outputs, ``true_fraction`` (the share of steps at true) for a Boolean, and ``values`` (the
    distinct values, at most :attr:`MAX_VALUES`) for a String. ``changes`` counts the steps at
    which the value differs from the step before.
    """

    #: distinct String values kept per variable
    MAX_VALUES = 20

    def __init__(self, variables: Sequence[str] | None = None):
        self.variables = None if variables is None else list(variables)
        self.result: dict = {}

    def start(self, info: RunInfo) -> None:
        names = self.variables if self.variables is not None else info.qualified_names()
        self._where = []
        for name in names:
            where = info.locate(name)
            if where is None:
                raise KeyError(f"summary: no output {name!r} in this run")
            self._where.append(where)
        self.names = list(names)
        self.types = [info.output_types[s][j] for s, j in self._where]
        self._n = 0
        self._first: list = [None] * len(names)
        self._last: list = [None] * len(names)
        self._min: list = [None] * len(names)
        self._max: list = [None] * len(names)
        self._sum = [0.0] * len(names)
        self._changes = [0] * len(names)
        self._values: list[list] = [[] for _ in names]

    def observe(self, k: int, t: float, outputs: Sequence[list]) -> None:
        first = self._n == 0
        for c, (s, j) in enumerate(self._where):
            v = outputs[s][j]
            if first:
                self._first[c] = self._min[c] = self._max[c] = v
            else:
                if v != self._last[c]:
                    self._changes[c] += 1
                kind = self.types[c]
                if kind != "String" and kind != "Boolean":
                    if v < self._min[c]:
                        self._min[c] = v
                    elif v > self._max[c]:
                        self._max[c] = v
            self._last[c] = v
            kind = self.types[c]
            if kind == "String":
                vals = self._values[c]
                if v not in vals and len(vals) < self.MAX_VALUES:
                    vals.append(v)
            else:
                self._sum[c] += v
        self._n += 1
        return None

    def finish(self, result: RunResult) -> None:
        out: dict[str, Any] = run_fields(result)
        n = self._n
        stats: dict[str, dict] = {}
        for c, name in enumerate(self.names):
            kind = self.types[c]
            item: dict[str, Any] = {"type": kind, "first": self._first[c],
                                    "final": self._last[c], "changes": self._changes[c]}
            if n and kind in _NUMERIC:
                item.update(min=self._min[c], max=self._max[c], mean=self._sum[c] / n)
            elif n and kind == "Boolean":
                item["true_fraction"] = self._sum[c] / n
            elif kind == "String":
                item["values"] = list(self._values[c])
            stats[name] = item
        out["variables"] = stats
        self.result = finite_or_none(out)
