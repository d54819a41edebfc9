"""The controller's compiled twin (components/_native_controller.c, ``controller_step``) against
its Python (``Controller.step``): two controllers stepped side by side on the same random
inputs, one with the twin and one in Python, have the same outputs and the same state, bit for
bit and type for type, at every step, through normal mode, the alarm, isolations, the degraded
mode, give-ups, clears and changes of step size, with each of the three fault laws; the twin
takes every step of finite inputs and leaves to the Python, unchanged, the state of a step it
does not take; twin and Python steps alternate on one state; a closed-loop flight with a total
loss is the same with and without the twins."""
from __future__ import annotations

import dataclasses
import math
import random
import shutil
import struct
import types

import numpy
import pytest

from quadfdi.components import compiled
from quadfdi.components.controller import IN, PROFILES, Controller

TWINS = compiled.twins
pytestmark = pytest.mark.skipif(TWINS is None and not shutil.which("cc"),
                                reason="no C compiler: the package was built without its "
                                "compiled twins")

BASE = PROFILES["mocap"]
CONTROLLERS = {
    **{name: p for name, p in PROFILES.items()},
    "tilt rate limit, rate filter": dataclasses.replace(BASE, tilt_rate_max=3.0,
                                                        rate_filter_tau=0.01),
    "no motor lag, no alarm law": dataclasses.replace(BASE, tau_up=0.0, tau_down=0.0,
                                                      alarm_yaw_release=0, alarm_lowering=0.0),
    "lag rising only, no low-passes": dataclasses.replace(BASE, tau_down=0.0, acc_ref_tau=0.0,
                                                          give_up_tau=0.0, vel_filter_tau=0.0),
    "vertical force first, long alarm": dataclasses.replace(BASE, fault_vertical_weight=0.0,
                                                            alarm_lowering=0.5),
    "latency compensated": dataclasses.replace(BASE, latency_comp=10),
    "latency compensated, one step": dataclasses.replace(PROFILES["outdoor"], latency_comp=1),
    "fault law 1 (reduced attitude)": dataclasses.replace(BASE, fault_law=1),
    "fault law 0 (the paper's)": dataclasses.replace(BASE, fault_law=0),
}


def canon(v):
    """A value with every float as its bits and every type kept: what "the same" means."""
    if isinstance(v, float):
        return ("float", struct.pack("<d", v))
    if isinstance(v, bool) or isinstance(v, int) or v is None:
        return (type(v).__name__, v)
    if isinstance(v, (list, tuple)):
        return (type(v).__name__, [canon(x) for x in v])
    if isinstance(v, dict):
        return {k: canon(x) for k, x in v.items()}
    raise TypeError(type(v))


class Spy:
    """compiled.twins with its controller_step counted: which steps the twin took."""

    def __init__(self):
        self.taken = []

    def install(self, monkeypatch):
        real = TWINS

        def controller_step(*args):
            out = real.controller_step(*args)
            self.taken.append(out is not None)
            return out

        names = {n: getattr(real, n) for n in dir(real) if not n.startswith("__")}
        names["controller_step"] = controller_step
        monkeypatch.setattr(compiled, "twins", types.SimpleNamespace(**names))


def schedule(rng, n):
    """Segments of a flight's decisions: (length, fault, rotor, alpha of the isolated rotor
    (None: all 1 / a partial loss drifting), dt)."""
    out, k = [], 0
    while k < n:
        length = rng.randint(60, 400)
        kind = rng.choice(["normal", "normal", "alarm", "isolated", "isolated", "clear"])
        rotor = rng.randint(1, 4)
        alpha = rng.choice([1.0, rng.uniform(0.2, 0.85), rng.uniform(0.85, 1.0), None])
        dt = rng.choice([0.001, 0.001, 0.001, 0.002, 0.005])
        fault, isolated = {"normal": (0, 0), "alarm": (1, 0), "isolated": (1, rotor),
                           "clear": (0, rotor)}[kind]
        out.append((length, fault, isolated, rotor, alpha, dt))
        k += length
    return out


def flight_inputs(rng, u, fault, isolated, rotor, alpha, k):
    """Random measured state and references around a flight, now and then wild (80 deg tilts,
    fast spins, large errors that saturate the allocation and the tilt limit), with ints and
    rounding cases among the integer inputs and a few ints among the others."""
    wild = rng.random() < 0.05
    for i in range(3):
        u[IN.eta + i] = rng.gauss(0.0, 0.8 if wild else 0.08)
        u[IN.eta_dot + i] = rng.gauss(0.0, 20.0 if wild else 0.5)
        u[IN.pos + i] = rng.gauss(0.0, 3.0 if wild else 0.2)
        u[IN.vel + i] = rng.gauss(0.0, 3.0 if wild else 0.3)
        u[IN.pos_ref + i] = rng.gauss(0.0, 0.3)
        u[IN.vel_ref + i] = rng.gauss(0.0, 0.3)
        u[IN.acc_ref + i] = rng.gauss(0.0, 0.5)
    u[IN.eta + 2] = rng.uniform(-3.5, 3.5) if rng.random() < 0.3 else u[IN.eta + 2]
    u[IN.yaw_ref] = rng.uniform(-4.0, 4.0)
    if rng.random() < 0.02:  # ints pass through some outputs and filters as they are
        u[rng.choice([IN.yaw_ref, IN.eta_dot, IN.acc_ref, IN.pos + 1, IN.vel])] = \
            rng.randint(-1, 1)
    u[IN.fault] = rng.choice([fault, float(fault), fault + rng.choice([-0.4, 0.4])])
    u[IN.rotor] = rng.choice([isolated, float(isolated), isolated + rng.choice([-0.4, 0.4])])
    if rng.random() < 0.01:  # round half to even
        u[IN.fault], u[IN.rotor] = rng.choice([(0.5, 1.5), (1.5, 2.5), (1.0, 3.5), (1.0, 0.5)])
    for j in range(4):
        u[IN.alpha_hat + j] = rng.choice([1.0, 0.0, rng.uniform(-0.1, 0.05)])
    if alpha is None:
        alpha = 0.5 + 0.45 * math.sin(k * 0.01)
    u[IN.alpha_hat + rotor - 1] = alpha + rng.gauss(0.0, 0.02)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_controller_twin_is_the_python_bit_for_bit(name, monkeypatch):
    p = CONTROLLERS[name]
    twin, python = Controller(p), Controller(p)
    assert twin._flat is not None
    spy = Spy()
    spy.install(monkeypatch)
    rng = random.Random(name)
    k, t, modes = 0, 0.0, set()
    for length, fault, isolated, rotor, alpha, dt in schedule(rng, 4000):
        for _ in range(length):
            u = list(twin.u)
            flight_inputs(rng, u, fault, isolated, rotor, alpha, k)
            twin.u, python.u = list(u), list(u)
            monkeypatch.setattr(compiled, "NATIVE", True)
            twin.step(t, dt)
            monkeypatch.setattr(compiled, "NATIVE", False)
            python.step(t, dt)
            assert canon(twin.y) == canon(python.y), (k, u)
            assert canon(twin.get_state()) == canon(python.get_state()), (k, u)
            assert twin._err == python._err and twin._att_next == python._att_next
            assert spy.taken[-1], (k, twin.mode)  # the twin took it: finite inputs
            modes.add(twin.mode)
            k, t = k + 1, t + dt
    assert len(spy.taken) == k
    assert 0 in modes and len(modes) >= 3, modes  # normal mode and fault modes both flown


def test_twin_and_python_steps_alternate_on_one_state(monkeypatch):
    """One controller whose steps go to the twin or the Python at random is, at every step,
    the controller that steps only its Python."""
    mixed, python = Controller(CONTROLLERS["tilt rate limit, rate filter"]), \
        Controller(CONTROLLERS["tilt rate limit, rate filter"])
    rng = random.Random("alternate")
    k = 0
    for length, fault, isolated, rotor, alpha, dt in schedule(rng, 3000):
        for _ in range(length):
            u = list(mixed.u)
            flight_inputs(rng, u, fault, isolated, rotor, alpha, k)
            mixed.u, python.u = list(u), list(u)
            monkeypatch.setattr(compiled, "NATIVE", rng.random() < 0.5)
            mixed.step(k * 0.001, dt)
            monkeypatch.setattr(compiled, "NATIVE", False)
            python.step(k * 0.001, dt)
            assert canon(mixed.get_state()) == canon(python.get_state()), k
            k += 1


def test_the_twin_leaves_to_the_python_what_it_does_not_take(monkeypatch):
    """Inputs that are not finite numbers, ints beyond 2**53, a bool, a numpy float (whose
    arithmetic in Python keeps its type): the twin returns None and changes nothing, and the
    step is the Python's (its error where it raises one)."""
    c = Controller()
    c.step(0.0, 0.001)

    def attempt(u):
        state = canon(c.get_state())
        out = TWINS.controller_step(u, c.y, c.integ, c._err, c.motors, c.est, c.acc, c.rates,
                                    c.att_ref, c.mode, c.given_up, c.held, c.alpha_f,
                                    c.alarm_time, 0.001, c._step_constants(0.001), c._flat)
        assert canon(c.get_state()) == state
        return out

    assert attempt(list(c.u)) is not None
    for i, bad in ((IN.fault, math.nan), (IN.rotor, math.inf), (IN.eta + 2, math.inf),
                   (IN.pos, math.nan), (IN.yaw_ref, 2 ** 60), (IN.vel, "1.0"),
                   (IN.vel, numpy.float64(0.5)), (IN.fault, True)):
        u = list(c.u)
        u[i] = bad
        assert attempt(u) is None, (i, bad)
    c.u[IN.eta] = math.inf
    monkeypatch.setattr(compiled, "NATIVE", True)
    with pytest.raises(ValueError, match="math domain error"):  # math.sin(inf), the Python's
        c.step(0.001, 0.001)
    with pytest.raises(ValueError, match="controller_constants"):
        TWINS.controller_step(c.u, c.y, c.integ, c._err, c.motors, c.est, c.acc, c.rates,
                              c.att_ref, c.mode, c.given_up, c.held, c.alpha_f, c.alarm_time,
                              0.001, c._step_constants(0.001), c._flat[:-8])


def test_a_real_given_as_an_int_leaves_the_controller_to_its_python():
    """A Real parameter given as an int passes through the Python's outputs as an int (the
    probe thrust, f_max at saturation): no twin for that controller."""
    c = Controller(dataclasses.replace(BASE, f_max=6))
    assert c._flat is None
    assert Controller()._flat is not None


def test_a_flight_with_a_total_loss_is_the_same_with_and_without_the_twins(monkeypatch):
    """The closed loop of every component, in-process, through the loss of rotor 2 at 3 s:
    every output of every step has the same bits with the components stepping their Python;
    the controller's twin took every step."""
    from quadfdi.orchestrator.observers import Recorder
    from quadfdi.orchestrator.paths import SCENARIO_DIR
    from quadfdi.orchestrator.run import build_master
    from quadfdi.orchestrator.scenario import load_scenario

    scenario = load_scenario(SCENARIO_DIR / "square_rotor2_loss.json")
    tables = []
    spy = Spy()
    for native in (True, False):
        monkeypatch.setattr(compiled, "NATIVE", native)
        if native:
            spy.install(monkeypatch)
        rec = Recorder()
        build_master(scenario, "jacobi", None, "inprocess", None).run(4000, scenario.events,
                                                                      [rec])
        tables.append([[struct.pack("<d", v) for v in c.tolist()] for c in rec.columns()])
        monkeypatch.setattr(compiled, "twins", TWINS)
    assert len(tables[0][0]) == 4001 and tables[0] == tables[1]
    assert len(spy.taken) == 4000 and all(spy.taken)
