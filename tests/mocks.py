"""Mock components: a factory (:func:`make_component`) and the mocks of the master tests, a
counter, a one-step relay and a logger.

They follow the component interface (``components/interface.py``) exactly, so the same master
code paths run as for the real models. The system ``tests/data/mock_system`` wires
counter.c -> relay.x, relay.y -> log.x.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, make_dataclass
from pathlib import Path

from quadfdi.components.interface import Component, Var
from quadfdi.components.params import param

DATA = Path(__file__).parent / "data"
MOCK_SYSTEM = DATA / "mock_system"
OPEN_LOOP = DATA / "open_loop"


@dataclass(frozen=True)
class NoParams:
    """A component without parameters."""


def make_component(name: str, inputs=(), outputs=(), params=None, *, step=None, reset=None,
                   update=None, state=None) -> type:
    """A small :class:`Component` class for tests.

    ``inputs``/``outputs`` are :class:`Var` tuples; ``params`` a Params dataclass instance,
    a dict ``{field: (default, unit, doc, lo, hi)}`` or None. ``step(c, t, dt)``, ``reset(c)``
    and ``update(c)`` give its behaviour (defaults: outputs keep their start values, ``reset``
    calls ``update``); ``state`` names the attributes ``get_state``/``set_state`` carry.
    """
    if isinstance(params, dict):
        fields = [(k, type(v[0]), param(*v)) for k, v in params.items()]
        params = make_dataclass(f"{name.capitalize()}Params", fields, frozen=True)()
    defaults = params if params is not None else NoParams()
    keep = tuple(state or ())

    def _update(self):
        if update is not None:
            update(self)

    def _reset(self):
        if reset is not None:
            reset(self)
        self.update_outputs()

    def _step(self, t, dt):
        if step is not None:
            step(self, t, dt)
        self.update_outputs()

    def _init(self, p=None):
        Component.__init__(self, p)
        self.reset()

    body = {
        "NAME": name, "INPUTS": tuple(inputs), "OUTPUTS": tuple(outputs),
        "default_params": classmethod(lambda cls: defaults),
        "__init__": _init, "reset": _reset, "step": _step, "update_outputs": _update,
        "get_state": lambda self: {k: getattr(self, k) for k in keep},
        "set_state": lambda self, s: ([setattr(self, k, s[k]) for k in keep],
                                      self.update_outputs()) and None,
    }
    return type(name.capitalize(), (Component,), body)


def _counter_reset(c):
    c.n, c.time, c.times = c.params.start, 0.0, []


def _counter_step(c, t, dt):
    if t >= c.params.fail_at:
        raise RuntimeError("boom")
    c.times.append(t)
    c.n += 1
    c.time = t + dt


#: output ``c``: start + number of steps taken; ``time``: the time the outputs belong to
Counter = make_component(
    "counter", (), (Var("c", "1", "count"), Var("time", "s", "time of the outputs")),
    {"start": (0.0, "1", "count before the first step", -1e6, 1e6),
     "fail_at": (1e9, "s", "a step starting at or after this time raises", 0.0)},
    reset=_counter_reset, step=_counter_step,
    update=lambda c: setattr(c, "y", [c.n, c.time]), state=("n", "time"))

#: a unit delay: after step(t, dt), ``y`` is the input ``x`` held over the step; during
#: initialization ``y`` follows ``x`` directly
Relay = make_component(
    "relay", (Var("x", "1", "input"),), (Var("y", "1", "the input of the last step"),),
    update=lambda c: setattr(c, "y", [c.u[0]]))


def _log_step(c, t, dt):
    c.seen.append((t, *c.u))
    c.echo = c.u[0]


#: records ``(t, x, z, flag)`` at the start of every step; ``echo`` is the last x
Log = make_component(
    "log", (Var("x", "1", "logged input"), Var("z", "1", "unconnected input", start=1.0),
            Var("flag", "", "unconnected integer input", "Integer", 0)),
    (Var("echo", "1", "x of the last step"),),
    reset=lambda c: (setattr(c, "seen", []), setattr(c, "echo", 0.0)) and None,
    step=_log_step, update=lambda c: setattr(c, "y", [c.echo]), state=("seen", "echo"))

CounterParams = type(Counter.default_params())
REGISTRY = {"counter": Counter, "relay": Relay, "log": Log}


def write_scenario(folder: Path, name: str = "scenario.json", **fields) -> Path:
    """A scenario JSON file in ``folder`` (``system`` defaults to the mock system)."""
    fields.setdefault("system", str(MOCK_SYSTEM))
    path = Path(folder) / name
    path.write_text(json.dumps(fields), encoding="utf-8")
    return path


def short_hover_loss(folder: Path, end: float, onset: float) -> Path:
    """The shipped hover scenario with rotor 2 lost (``hover_rotor2_loss.json``), cut to ``end``
    s with its events at ``onset`` s at the latest, as ``hover.json`` in ``folder``."""
    from quadfdi.orchestrator.scenario import DEFAULT_SYSTEM

    data = json.loads((DEFAULT_SYSTEM / "scenarios" / "hover_rotor2_loss.json").read_text())
    data.update(system=str(DEFAULT_SYSTEM), end=end)
    for ev in data["events"]:
        ev["time"] = min(ev["time"], onset)
    path = Path(folder) / "hover.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def stub_class(element) -> type:
    """A do-nothing component whose variables are an SSD element's connectors."""
    def var(c):
        return Var(c.name, c.unit, "", c.type, 0 if c.type == "Integer" else 0.0)

    return make_component(element.name,
                          tuple(var(c) for c in element.connectors if c.kind == "input"),
                          tuple(var(c) for c in element.connectors if c.kind == "output"))
