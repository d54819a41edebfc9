"""Mock components for the master tests: a counter, a one-step relay, a logger, a failing counter.

They follow ``components/base.py`` exactly, so the same master code paths run as for the real
models. The system ``tests/data/mock_system`` wires counter.c -> relay.x, relay.y -> log.x.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quadfdi.components.base import Component, Var, param

DATA = Path(__file__).parent / "data"
MOCK_SYSTEM = DATA / "mock_system"
OPEN_LOOP = DATA / "open_loop"


@dataclass(frozen=True)
class CounterParams:
    start: float = param(0.0, "1", "count before the first step", -1e6, 1e6)
    fail_at: float = param(1e9, "s", "a step starting at or after this time raises", 0.0)


class Counter(Component):
    """Output ``c``: start + number of steps taken; ``time``: the time the outputs belong to."""

    NAME = "counter"
    OUTPUTS = (Var("c", "1", "count"), Var("time", "s", "time of the outputs"))

    @classmethod
    def default_params(cls):
        return CounterParams()

    def __init__(self, params=None):
        super().__init__(params)
        self.reset()

    def reset(self):
        self.n = self.params.start
        self.time = 0.0
        self.times = []
        self.update_outputs()

    def step(self, t, dt):
        if t >= self.params.fail_at:
            raise RuntimeError("boom")
        self.times.append(t)
        self.n += 1
        self.time = t + dt
        self.update_outputs()

    def update_outputs(self):
        self.y = [self.n, self.time]

    def get_state(self):
        return {"n": self.n, "time": self.time}

    def set_state(self, s):
        self.n, self.time = s["n"], s["time"]
        self.update_outputs()


@dataclass(frozen=True)
class NoParams:
    pass


class Relay(Component):
    """A unit delay: after step(t, dt), ``y`` is the input ``x`` held over the step; during
    initialization ``y`` follows ``x`` directly."""

    NAME = "relay"
    INPUTS = (Var("x", "1", "input"),)
    OUTPUTS = (Var("y", "1", "the input of the last step"),)

    @classmethod
    def default_params(cls):
        return NoParams()

    def __init__(self, params=None):
        super().__init__(params)
        self.reset()

    def reset(self):
        self.update_outputs()

    def update_outputs(self):
        self.y = [self.u[0]]

    def step(self, t, dt):
        self.y = [self.u[0]]

    def get_state(self):
        return {}

    def set_state(self, s):
        pass


class Log(Component):
    """Records ``(t, x, z, flag)`` at the start of every step; ``echo`` is the last x."""

    NAME = "log"
    INPUTS = (Var("x", "1", "logged input"), Var("z", "1", "unconnected input", start=1.0),
              Var("flag", "", "unconnected integer input", "Integer", 0))
    OUTPUTS = (Var("echo", "1", "x of the last step"),)

    @classmethod
    def default_params(cls):
        return NoParams()

    def __init__(self, params=None):
        super().__init__(params)
        self.reset()

    def reset(self):
        self.seen = []
        self.y = [0.0]

    def step(self, t, dt):
        self.seen.append((t, *self.u))
        self.y = [self.u[0]]

    def get_state(self):
        return {"seen": list(self.seen)}

    def set_state(self, s):
        self.seen = list(s["seen"])


REGISTRY = {"counter": Counter, "relay": Relay, "log": Log}


def write_scenario(folder: Path, name: str = "scenario.json", **fields) -> Path:
    """A scenario JSON file in ``folder`` (``system`` defaults to the mock system)."""
    import json

    fields.setdefault("system", str(MOCK_SYSTEM))
    path = Path(folder) / name
    path.write_text(json.dumps(fields), encoding="utf-8")
    return path


def importable(name: str) -> bool:
    """Whether ``quadfdi.components.<name>`` can be imported (controller, detector come later)."""
    import importlib

    try:
        importlib.import_module(f"quadfdi.components.{name}")
    except ImportError:
        return False
    return True


def stub_class(element) -> type:
    """A do-nothing component whose variables are an SSD element's connectors."""
    inputs = tuple(Var(c.name, c.unit, "", c.type, 0 if c.type == "Integer" else 0.0)
                   for c in element.connectors if c.kind == "input")
    outputs = tuple(Var(c.name, c.unit, "", c.type, 0 if c.type == "Integer" else 0.0)
                    for c in element.connectors if c.kind == "output")

    class Stub(Component):
        NAME = element.name
        INPUTS = inputs
        OUTPUTS = outputs

        @classmethod
        def default_params(cls):
            return NoParams()

        def reset(self):
            pass

        def step(self, t, dt):
            pass

    Stub.__name__ = f"Stub_{element.name}"
    return Stub


def registry_with_stubs(system) -> dict:
    """The real component classes where their modules exist, stubs from the SSD otherwise."""
    from quadfdi.components import component_class

    out = {}
    for el in system.elements:
        out[el.stem] = component_class(el.stem) if importable(el.stem) else stub_class(el)
    return out
