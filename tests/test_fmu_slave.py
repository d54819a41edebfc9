"""The FMU adapter's slave class called directly, without an FMU binary.

Covers what the five components do not exercise yet: a tunable parameter, outputs read during
initialization, and the FMU state dict. The component is a first-order decay defined here.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import pytest
from pythonfmu.enums import Fmi2Status

from quadfdi.components.interface import Component, Var
from quadfdi.components.params import param
from quadfdi.components.errors import StateError
from quadfdi.fmus.adapter import ComponentSlave


@dataclass(frozen=True)
class DecayParams:
    rate: float = param(2.0, "1/s", "decay rate k", 0.0, 100.0, lo_open=True, tunable=True)
    x0: float = param(1.0, "m", "initial value", -10.0, 10.0)
    order: int = param(1, "", "unused integer", 0, 3, type="Integer")


class Decay(Component):
    """x' = -k x + u, integrated exactly over each step."""

    NAME = "decay"
    INPUTS = (Var("u", "m/s", "inflow", lo=-5.0, hi=5.0),)
    OUTPUTS = (Var("x", "m", "value"), Var("steps", "", "steps taken", "Integer", 0))

    @classmethod
    def default_params(cls):
        return DecayParams()

    def __init__(self, params=None):
        super().__init__(params)
        self.reset()

    def reset(self):
        self.x, self.n = self.params.x0, 0
        self.update_outputs()

    def update_outputs(self):
        self.y = [self.x, self.n]

    def step(self, t, dt):
        k = self.params.rate
        e = math.exp(-k * dt)
        self.x = self.x * e + self.u[0] / k * (1.0 - e)
        self.n += 1
        self.update_outputs()

    def get_state(self):
        return {"x": self.x, "n": self.n}

    def set_state(self, s):
        self.x, self.n = float(s["x"]), int(s["n"])
        self.update_outputs()


class DecaySlave(ComponentSlave):
    component = "decay"
    components_package = "quadfdi.components"

    def _component_class(self):
        return Decay


def _slave():
    s = DecaySlave(instance_name="decay", resources=".")
    s.vr = {v.name: ref for ref, v in s.vars.items()}
    return s


def _get(s, name):
    return s.vars[s.vr[name]].getter()


def _set(s, name, value):
    s.vars[s.vr[name]].setter(value)


def _errors(s):
    return [m.msg for m in s.log_queue if m.status == Fmi2Status.error]


def test_variables_follow_the_component():
    s = _slave()
    kinds = {v.name: (v.causality.name, v.variability.name, type(v).__name__)
             for v in s.vars.values()}
    assert kinds == {"u": ("input", "continuous", "Real"), "x": ("output", "continuous", "Real"),
                     "steps": ("output", "discrete", "Integer"),
                     "rate": ("parameter", "tunable", "Real"),
                     "x0": ("parameter", "fixed", "Real"),
                     "order": ("parameter", "fixed", "Integer")}
    assert s.variable_metadata()["u"] == {"unit": "m/s", "start": 0.0, "description": "inflow",
                                          "min": -5.0, "max": 5.0}


def test_outputs_during_initialization_follow_parameters_and_inputs():
    s = _slave()
    s.enter_initialization_mode()
    _set(s, "x0", 3.0)
    assert _get(s, "x") == 3.0
    _set(s, "x0", 11.0)  # not allowed: the output keeps the last good one until exit reports it
    assert _get(s, "x") == 3.0
    with pytest.raises(ValueError, match=r"decay.x0 = 11.0 is not allowed: within \[-10, 10\]"):
        s.exit_initialization_mode()
    assert _errors(s) == ["exit_initialization_mode: parameter decay.x0 = 11.0 is not allowed: "
                          "within [-10, 10]"]


def test_a_tunable_parameter_changes_between_steps_and_keeps_the_state():
    s = _slave()
    s.enter_initialization_mode()
    _set(s, "u", 1.0)
    s.exit_initialization_mode()
    assert s.do_step(0.0, 0.1)
    x1 = _get(s, "x")
    _set(s, "rate", 4.0)
    assert s.do_step(0.1, 0.1)
    e = math.exp(-0.4)
    assert _get(s, "x") == x1 * e + 1.0 / 4.0 * (1.0 - e)
    assert _get(s, "steps") == 2
    _set(s, "rate", -1.0)
    assert not s.do_step(0.2, 0.1)
    assert _errors(s) == ["parameter decay.rate = -1.0 is not allowed: within (0, 100]; the "
                          "previous values are kept"]
    assert _get(s, "rate") == 4.0 and _get(s, "steps") == 2
    assert s.do_step(0.2, 0.1) and _get(s, "steps") == 3


def test_a_fixed_parameter_is_ignored_while_stepping():
    s = _slave()
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    _set(s, "x0", 2.0)
    assert _get(s, "x0") == 1.0
    assert _errors(s) == ["parameter decay.x0 is fixed: it can be set only before "
                          "fmi2ExitInitializationMode; 2.0 ignored"]


def test_an_input_outside_its_range_is_refused():
    s = _slave()
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    _set(s, "u", 6.0)
    assert not s.do_step(0.0, 0.1)
    assert _errors(s) == ["input decay.u = 6.0 is not allowed: within [-5, 5]"]
    assert _get(s, "steps") == 0


def test_the_state_is_plain_json_and_restores_everything():
    s = _slave()
    s.enter_initialization_mode()
    _set(s, "x0", 2.0)
    _set(s, "u", 0.5)
    s.exit_initialization_mode()
    s.do_step(0.0, 0.1)
    state = s._get_fmu_state()
    blob = DecaySlave._fmu_state_to_bytes(state)
    assert json.loads(blob) == state
    x, n = _get(s, "x"), _get(s, "steps")
    s.do_step(0.1, 0.1)
    _set(s, "u", 2.0)
    other = _slave()
    for target in (s, other):
        target._set_fmu_state(DecaySlave._fmu_state_from_bytes(blob))
        assert (_get(target, "x"), _get(target, "steps")) == (x, n)
        assert (_get(target, "x0"), _get(target, "u")) == (2.0, 0.5)
        assert target.do_step(0.1, 0.1)
    assert _get(s, "x") == _get(other, "x")


def test_a_state_that_is_not_json_is_reported_when_set():
    s = _slave()
    state = DecaySlave._fmu_state_from_bytes(b"\xff garbage")
    with pytest.raises(StateError, match="serialized state is not valid JSON"):
        s._set_fmu_state(state)


class Brittle(Decay):
    """Decay whose third step fails after advancing, and whose step count is a NaN after the
    second (a value no C int holds)."""

    def step(self, t, dt):
        super().step(t, dt)
        if self.n == 3:
            raise RuntimeError("broken model")

    def update_outputs(self):
        self.y = [self.x, math.nan if self.n == 2 else self.n]


class BrittleSlave(DecaySlave):
    def _component_class(self):
        return Brittle


def test_the_lane_steps_refuses_and_never_steps_twice():
    """The native layer's direct lane, called as the layer calls it: a step done (0), refused
    without advancing (1), done with outputs the arrays cannot hold (2: read the long way), and
    one that fails part-way (3: the layer then calls fmi2DoStep, which reports it and does not
    step again)."""
    s = BrittleSlave(instance_name="brittle", resources=".")
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    opened = s._lane_open()
    vr = {v.name: ref for ref, v in s.vars.items()}
    assert opened[0] == len(s.vars)
    assert opened[2] == (vr["u"],) and opened[4] == () and opened[6] == (vr["x"],) \
        and opened[8] == (vr["steps"],)
    rin, _, rout, iout = s._lane_arrays
    rin[0] = 1.0
    assert s._lane_step(0.0, 0.1, 1) == 0
    c = s._inst.component
    assert c.n == 1 and s._inst.u == [1.0] and list(rout) == [c.x] and list(iout) == [1]
    rin[0] = 50.0  # outside [-5, 5]: refused, not advanced
    assert s._lane_step(0.1, 0.1, 1) == 1 and c.n == 1
    rin[0] = 1.0
    assert s._lane_step(0.1, 0.1, 1) == 2 and c.n == 2  # the NaN step count
    with pytest.raises(ValueError):  # read the long way, the value is reported
        s.get_integer([vr["steps"]])
    assert s._lane_step(0.2, 0.1, 0) == 3 and c.n == 3
    with pytest.raises(RuntimeError, match="broken model"):
        s.do_step(0.2, 0.1)
    assert c.n == 3  # reported, not stepped again
    assert any("broken model" in m.msg for m in s.log_queue if m.status == Fmi2Status.fatal)
    assert s._lane_pull() is True and list(rin) == [1.0]
