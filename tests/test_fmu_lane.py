"""The native layer's direct lane (fmus/native/quadfdi_fmi2.c, "the direct lane").

While an FMU steps, its inputs and outputs are copied in C and fmi2DoStep is one Python call; all
else goes through pythonfmu's layer. Two instances of the same FMU, one with the lane and one
with it switched off (``QUADFDI_FMU_LANE=0``, read when an FMU's library is loaded: each
instance here is extracted to a folder of its own, so each loads a library of its own), are
driven through the same sequence of calls, the lane's and every other kind mixed in: every value
and status they return must be the same, bit for bit.
"""
from __future__ import annotations

import ctypes
import math
import os
import struct

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from quadfdi.fmus.native import compiler

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(compiler() is None, reason="no C compiler: no native layer")]


class Driven:
    """One controller FMU instance, its lane on or off; every call's status is kept."""

    def __init__(self, path, tmp, lane: bool):
        old = os.environ.get("QUADFDI_FMU_LANE")
        os.environ["QUADFDI_FMU_LANE"] = "1" if lane else "0"
        try:
            md = read_model_description(str(path))
            where = extract(str(path), unzipdir=str(tmp / ("on" if lane else "off")))
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=where,
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName="controller")
            self.messages: list[str] = []

            def logger(env, instance, status, category, message):
                self.messages.append(message.decode("utf-8", "replace") if message else "")

            libc = ctypes.CDLL(None)
            self._callbacks = fmi2CallbackFunctions()
            self._logger = fmi2CallbackLoggerTYPE(logger)
            self._callbacks.logger = self._logger
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        finally:
            if old is None:
                os.environ.pop("QUADFDI_FMU_LANE", None)
            else:
                os.environ["QUADFDI_FMU_LANE"] = old
        self.vars = {v.name: v for v in md.modelVariables}
        state = self.fmu.dll.quadfdiLaneState
        state.restype, state.argtypes = ctypes.c_int, [ctypes.c_void_p]
        self._state = state
        self.log: list = []
        self.notes: dict = {}
        f = self.fmu._functions
        self._raw = f

    def lane_state(self) -> int:
        return self._state(self.fmu.component)

    def call(self, name, *args):
        st = self._raw[name](self.fmu.component, *args)
        self.log.append((name, st))
        return st

    def get(self, fam, names):
        ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int}[fam]
        vr = (ctypes.c_uint * len(names))(*[self.vars[n].valueReference for n in names])
        val = (ctype * len(names))()
        st = self.call(f"fmi2Get{fam}", vr, len(names), val)
        return ("get", st, [struct.pack("<d", v) if fam == "Real" else v for v in val])

    def set(self, fam, names, values):
        ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int}[fam]
        vr = (ctypes.c_uint * len(names))(*[self.vars[n].valueReference for n in names])
        return self.call(f"fmi2Set{fam}", vr, len(names), (ctype * len(names))(*values))

    def step(self, t, dt=1e-3):
        return self.call("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(dt), 1)


def _script(d: Driven) -> list:
    """The same calls on either instance; everything they return."""
    out = []
    real_in = [n for n, v in d.vars.items() if v.causality == "input" and v.type == "Real"]
    int_in = [n for n, v in d.vars.items() if v.causality == "input" and v.type == "Integer"]
    real_out = [n for n, v in d.vars.items() if v.causality == "output" and v.type == "Real"]
    int_out = [n for n, v in d.vars.items() if v.causality == "output" and v.type == "Integer"]
    fixed = next(n for n, v in d.vars.items() if v.causality == "parameter" and v.type == "Real")
    starts = [float(d.vars[n].start) for n in real_in]

    def inputs(k):
        vals = []
        for n, s in zip(real_in, starts):
            v = d.vars[n]
            x = s + 0.01 * math.sin(0.3 * k + len(vals))
            lo = float(v.min) if v.min is not None else -math.inf
            hi = float(v.max) if v.max is not None else math.inf
            vals.append(min(max(x, lo), hi))
        return vals

    d.call("fmi2SetupExperiment", 0, 0.0, 0.0, 1, 10.0)
    d.call("fmi2EnterInitializationMode")
    d.call("fmi2ExitInitializationMode")
    d.notes["after init"] = d.lane_state()
    out.append(d.get("Real", real_out))           # before any step: pythonfmu's layer
    saved = None
    t = 0.0
    for k in range(40):
        d.set("Real", real_in, inputs(k))
        if k % 7 == 3:   # an input and a fixed parameter in one call: pythonfmu's layer; the
            # lane's next writes must not undo it
            out.append(("mixed", d.set("Real", [real_in[0], fixed], [starts[0] + 0.002, 0.5])))
        d.set("Integer", int_in, [1 if k >= 25 else 0, 3 if k >= 27 else 0])
        if k % 5 == 1:   # an input read back: pythonfmu's layer, after the lane's writes
            out.append(d.get("Real", real_in[:3]))
        if k == 10:
            state = ctypes.c_void_p()
            out.append(("get state", d.call("fmi2GetFMUstate", ctypes.byref(state))))
            saved = state
        out.append(("step", d.step(t)))
        d.notes.setdefault("after steps", set()).add(d.lane_state())
        t += 1e-3
        out.append(d.get("Real", real_out))
        out.append(d.get("Integer", int_out))
        out.append(d.get("Real", real_out[::-1][:3]))  # a subset, another order
        if k == 20:      # back to the state before step 10, and on from there
            out.append(("set state", d.call("fmi2SetFMUstate", saved)))
            out.append(d.get("Real", real_out))
            out.append(d.get("Real", real_in[:3]))
            d.set("Real", real_in[-1:], inputs(3)[-1:])  # one input: the others as restored
            t = 10e-3
    # a refused input: the step through pythonfmu's layer says why, and nothing advanced
    d.set("Real", real_in[:1], [math.nan])
    out.append(("bad step", d.step(t)))
    out.append(("message", any(real_in[0] in m for m in d.messages)))
    d.set("Real", real_in, inputs(0))
    out.append(("good step", d.step(t)))
    out.append(d.get("Real", real_out))
    # terminate, reset, initialize again, step
    out.append(("terminate", d.call("fmi2Terminate")))
    d.notes["after terminate"] = d.lane_state()
    out.append(("reset", d.call("fmi2Reset")))
    d.call("fmi2SetupExperiment", 0, 0.0, 0.0, 1, 10.0)
    d.call("fmi2EnterInitializationMode")
    d.call("fmi2ExitInitializationMode")
    d.notes["after reset"] = d.lane_state()
    for k in range(3):
        d.set("Real", real_in, inputs(k))
        out.append(("step", d.step(k * 1e-3)))
        out.append(d.get("Real", real_out))
    return out


@pytest.fixture
def pair(fmus, tmp_path):
    made = []

    def make(lane):
        made.append(Driven(fmus["controller"], tmp_path, lane))
        return made[-1]

    yield make
    for d in made:
        d.fmu.freeInstance()


def test_the_lane_returns_what_pythonfmus_layer_returns(pair):
    on, off = pair(True), pair(False)
    got_on, got_off = _script(on), _script(off)
    assert got_on == got_off
    # the lane was open on one (outputs current after every step) and off on the other
    assert off.notes == {"after init": -1, "after steps": {-1}, "after terminate": -1,
                         "after reset": -1}
    assert on.notes == {"after init": 1, "after steps": {3}, "after terminate": 0,
                        "after reset": 1}
    # the refused input: fmi2Error, with a message that names it
    assert ("bad step", 3) in got_on and ("message", True) in got_on
    assert all(st in (0, 3) for _, st in on.log)
