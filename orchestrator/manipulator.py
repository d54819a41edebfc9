"""The scenario manipulator: applies a scenario's events to the slaves' inputs (libcosim's
``scenario_manager``).

Modifier meanings follow libcosim: an input has at most one modifier; ``override`` replaces the
value (of any type: float, int, bool, str; an Enumeration as its int), ``bias`` adds to the
connected (or own, if unconnected) value of a Real or Integer input, ``reset`` removes the
modifier; a new event replaces the old one. Events at step k are applied, in file order, before
the step that starts at t_k; a modifier also acts on every value the master later copies into
that input (:meth:`ScenarioManipulator.modified`).
"""
from __future__ import annotations

from typing import Any, Iterable, Sequence

from .errors import QuadfdiError

__all__ = ["ACTIONS", "ScenarioManipulator"]

ACTIONS = ("override", "bias", "reset")


class ScenarioManipulator:
    """The events of one run (:class:`.scenario.Event`: ``step``, ``model``, ``variable``,
    ``action``, ``value``), bound to the slaves by :meth:`attach`."""

    def __init__(self, events: Iterable[Any] = ()):
        self.events = list(events)
        self.mods: list[dict] = []   # per slave: input index -> (is_override, value)
        self._evs: list[tuple] = []
        self._at = 0
        self.last = -1  # the slave the last applied (or failing) event touched

    def attach(self, slaves: Sequence, index: dict[str, int],
               source: dict[tuple[int, int], tuple[int, int]]) -> None:
        """Resolve the events' names against ``slaves`` (``index``: name -> position) and the
        wiring ``source`` ((slave, input) -> (slave, output)); QuadfdiError for an event that
        names no slave, no input or no action."""
        self._slaves, self._source = slaves, source
        self.mods = [{} for _ in slaves]
        self._own = [list(s.input_starts) for s in slaves]
        out = []
        for n, ev in enumerate(self.events):
            d = index.get(ev.model)
            if d is None:
                raise QuadfdiError(f"event {n}: no slave named {ev.model!r}; slaves: "
                                   f"{', '.join(index)}")
            try:
                i = slaves[d].input_names.index(ev.variable)
            except ValueError:
                raise QuadfdiError(f"event {n}: {ev.model} has no input {ev.variable!r}") from None
            if ev.action not in ACTIONS:
                raise QuadfdiError(f"event {n}: action {ev.action!r} is not allowed: "
                                   + " | ".join(ACTIONS))
            value = ev.value
            kind = slaves[d].input_types[i]
            if ev.action != "reset":
                value = _typed(kind, value)
                if ev.action == "bias" and kind not in ("Real", "Integer"):
                    raise QuadfdiError(f"event {n}: a bias on {ev.model}.{ev.variable}, "
                                       f"a {kind}: a bias adds to Real and Integer inputs only")
            out.append((ev.step, n, d, i, ev.action, value))
        out.sort(key=lambda e: (e[0], e[1]))
        self._evs = out
        self._at = 0

    @property
    def next_step(self) -> int:
        """The step of the next event, or -1 when none is left."""
        return self._evs[self._at][0] if self._at < len(self._evs) else -1

    def step_commencing(self, k: int, outs: Sequence[list]) -> None:
        """Apply the events of step ``k``; ``outs`` are the slaves' outputs at t_k (what a
        connected input holds). ``last`` is then the slave touched last (for errors)."""
        evs = self._evs
        while self._at < len(evs) and evs[self._at][0] == k:
            _, _, d, i, action, value = evs[self._at]
            m = self.mods[d]
            src = self._source.get((d, i))
            base = outs[src[0]][src[1]] if src is not None else self._own[d][i]
            if action == "reset":
                m.pop(i, None)
                eff = base
            elif action == "override":
                m[i] = (True, value)
                eff = value
            else:
                m[i] = (False, value)
                eff = base + value
            self.last = d
            self._slaves[d].set_inputs([i], [eff])
            self._at += 1

    @staticmethod
    def modified(m: dict, dst: Sequence[int], vals: list) -> list:
        """``vals`` for inputs ``dst`` with the standing modifiers ``m`` of their slave."""
        out = list(vals)
        for n, i in enumerate(dst):
            mod = m.get(i)
            if mod is not None:
                out[n] = mod[1] if mod[0] else out[n] + mod[1]
        return out


def _typed(kind: str, value: Any) -> Any:
    """``value`` in the form slaves take for an input of FMI type ``kind``."""
    if kind in ("Integer", "Enumeration"):
        return int(value)
    if kind == "Boolean":
        return bool(value)
    if kind == "String":
        return str(value)
    return value
