"""An FMI 2.0 co-simulation FMU as a slave of the master, over fmpy's ``FMU2Slave``.

Same interface and call order as :class:`.inprocess.InProcessSlave` (see :mod:`.base`). Values go
through preallocated ctypes arrays and fmpy's raw FMI functions, one ``fmi2Get/SetReal`` and one
``...Integer`` call per batch: fmpy's convenience methods build new arrays on every call, which
costs more than the FMU's own step at 1 ms. Every log message of the instance is kept; a call
that returns fmi2Error, fmi2Discard or fmi2Fatal raises :class:`..errors.SlaveError` carrying them,
the call and the time of the step it belongs to (every status goes through :meth:`FmuSlave._check`).
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

from ..errors import SlaveError
from .base import Slave

__all__ = ["FmuSlave"]

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FmuSlave(Slave):
    """One instance of the FMU at ``path`` named ``name``."""

    def __init__(self, name: str, path: str | Path, parameters: dict[str, Any] | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackLoggerTYPE, fmi2Integer,
                               fmi2Real, fmi2ValueReference)
        from fmpy.fmi1 import calloc, free

        self.name = name
        self.path = Path(path)
        self._unzip = tempfile.mkdtemp(prefix=f"quadfdi-{name}-")
        self._fmu = None
        self.messages: list[str] = []
        self._params = dict(parameters or {})
        md = read_model_description(str(self.path))
        self._vars = {v.name: v for v in md.modelVariables}
        ins = [v for v in md.modelVariables if v.causality == "input"]
        outs = [v for v in md.modelVariables if v.causality == "output"]
        self.input_names = tuple(v.name for v in ins)
        self.output_names = tuple(v.name for v in outs)
        self.input_types = tuple(v.type for v in ins)
        self.output_types = tuple(v.type for v in outs)
        self.input_starts = tuple(_start(v) for v in ins)
        self._in_vr = [v.valueReference for v in ins]
        self._out_vr = [v.valueReference for v in outs]
        # output batches: positions of Real and Integer outputs, with their value arrays
        self._out_real = [i for i, t in enumerate(self.output_types) if t == "Real"]
        self._out_int = [i for i, t in enumerate(self.output_types) if t != "Real"]
        self._real_t, self._int_t, self._vr_t = fmi2Real, fmi2Integer, fmi2ValueReference
        self._or_vr = (fmi2ValueReference * len(self._out_real))(
            *[self._out_vr[i] for i in self._out_real])
        self._or_val = (fmi2Real * len(self._out_real))()
        self._oi_vr = (fmi2ValueReference * len(self._out_int))(
            *[self._out_vr[i] for i in self._out_int])
        self._oi_val = (fmi2Integer * len(self._out_int))()
        # Real values then Integer values, put back into output order by one permutation
        where = {i: n for n, i in enumerate(self._out_real + self._out_int)}
        self._out_perm = [where[i] for i in range(len(outs))]
        self._set_cache: dict[tuple, tuple] = {}
        extract(str(self.path), unzipdir=self._unzip)

        def logger(env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if message else ""
            self.messages.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")

        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # no fmpy logger proxy: it keeps one Python logger per process (the last one set), and
        # pythonfmu FMUs format their messages themselves
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=name)
        f = self._fmu._functions
        self._get_real, self._get_int = f["fmi2GetReal"], f["fmi2GetInteger"]
        self._set_real, self._set_int = f["fmi2SetReal"], f["fmi2SetInteger"]
        self._do_step = f["fmi2DoStep"]
        self._raw = f
        self._instantiated = False
        self._fatal = False
        self._t: float | None = None  # start of the step being taken (None before the first)

    # --- errors ----------------------------------------------------------------------------
    def _check(self, what: str, status: int) -> None:
        """Raise SlaveError for fmi2Discard, fmi2Error or fmi2Fatal from the call ``what``."""
        if status <= 1:
            return
        msg = "; ".join(self.messages[-5:]) or "no message"
        label = _STATUS[status] if 0 <= status < 6 else str(status)
        self._fatal = self._fatal or status == 4
        raise SlaveError(self.name, self._t, f"{what} returned fmi2{label.capitalize()}: {msg}")

    # --- life cycle ------------------------------------------------------------------------
    def setup(self, start: float, stop: float) -> None:
        try:
            # logging on: the FMUs log only errors, and those are what a failed run reports
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception:
            raise SlaveError(self.name, None, "fmi2Instantiate failed: "
                             + ("; ".join(self.messages[-5:]) or "no message")) from None
        self._instantiated = True
        self._check("fmi2SetupExperiment",
                    self._raw["fmi2SetupExperiment"](self._fmu.component, 0, 0.0, start, 1, stop))
        if self._params:
            self.set_parameters(self._params)

    def set_parameters(self, values: dict[str, Any]) -> None:
        reals, ints = [], []
        for name, value in values.items():
            var = self._vars.get(name)
            if var is None:
                raise SlaveError(self.name, None, f"no variable {name!r} in {self.path.name}")
            (reals if var.type == "Real" else ints).append((var.valueReference, value))
        self._set_batch(reals, ints, "parameters")

    def _set_batch(self, reals, ints, what) -> None:
        c = self._fmu.component
        if reals:
            vr = (self._vr_t * len(reals))(*[r[0] for r in reals])
            val = (self._real_t * len(reals))(*[float(r[1]) for r in reals])
            self._check(f"fmi2SetReal ({what})", self._set_real(c, vr, len(reals), val))
        if ints:
            vr = (self._vr_t * len(ints))(*[r[0] for r in ints])
            val = (self._int_t * len(ints))(*[int(round(r[1])) for r in ints])
            self._check(f"fmi2SetInteger ({what})", self._set_int(c, vr, len(ints), val))

    def enter_initialization(self) -> None:
        self._check("fmi2EnterInitializationMode",
                    self._raw["fmi2EnterInitializationMode"](self._fmu.component))

    def exit_initialization(self) -> None:
        self._check("fmi2ExitInitializationMode",
                    self._raw["fmi2ExitInitializationMode"](self._fmu.component))

    def set_inputs(self, indices: Sequence[int], values: Sequence[Any]) -> None:
        key = tuple(indices)
        plan = self._set_cache.get(key)
        if plan is None:
            real_pos = [n for n, i in enumerate(indices) if self.input_types[i] == "Real"]
            int_pos = [n for n, i in enumerate(indices) if self.input_types[i] != "Real"]
            plan = (real_pos, (self._vr_t * len(real_pos))(*[self._in_vr[indices[n]]
                                                              for n in real_pos]),
                    (self._real_t * len(real_pos))(),
                    int_pos, (self._vr_t * len(int_pos))(*[self._in_vr[indices[n]]
                                                            for n in int_pos]),
                    (self._int_t * len(int_pos))())
            self._set_cache[key] = plan
        real_pos, rvr, rval, int_pos, ivr, ival = plan
        c = self._fmu.component
        if real_pos:
            rval[:] = [float(values[n]) for n in real_pos]
            st = self._set_real(c, rvr, len(real_pos), rval)
            if st > 1:
                self._check("fmi2SetReal", st)
        if int_pos:
            ival[:] = [int(round(values[n])) for n in int_pos]
            st = self._set_int(c, ivr, len(int_pos), ival)
            if st > 1:
                self._check("fmi2SetInteger", st)

    def get_all_outputs(self) -> list:
        c = self._fmu.component
        if self._out_real:
            st = self._get_real(c, self._or_vr, len(self._out_real), self._or_val)
            if st > 1:
                self._check("fmi2GetReal", st)
        if not self._out_int:
            return self._or_val[:]
        st = self._get_int(c, self._oi_vr, len(self._out_int), self._oi_val)
        if st > 1:
            self._check("fmi2GetInteger", st)
        both = self._or_val[:] + self._oi_val[:]
        return [both[j] for j in self._out_perm]

    def get_outputs(self, indices: Sequence[int]) -> list:
        out = self.get_all_outputs()
        return [out[i] for i in indices]

    def do_step(self, t: float, dt: float) -> None:
        self._t = t
        st = self._do_step(self._fmu.component, t, dt, 1)
        if st > 1:
            self._check("fmi2DoStep", st)

    # --- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) ------------------------------
    def save_state(self):
        """An opaque handle to the instance's whole state (fmi2GetFMUstate)."""
        return self._fmu.getFMUstate()

    def restore_state(self, state) -> None:
        self._fmu.setFMUstate(state)

    def serialize_state(self, state) -> bytes:
        return bytes(self._fmu.serializeFMUstate(state))

    def deserialize_state(self, data: bytes):
        return self._fmu.deSerializeFMUstate(data)

    def free_state(self, state) -> None:
        self._fmu.freeFMUstate(state)

    def terminate(self) -> None:
        """Terminate and free the instance and its unpacked files; never raises."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                if self._instantiated:
                    if not self._fatal:
                        self._raw["fmi2Terminate"](fmu.component)
                    self._raw["fmi2FreeInstance"](fmu.component)
                fmu.freeLibrary()
            except Exception:
                pass
        shutil.rmtree(self._unzip, ignore_errors=True)

    def __del__(self):  # pragma: no cover - safety net; the master calls terminate()
        try:
            self.terminate()
        except Exception:
            pass


def _start(v) -> Any:
    if v.start is None:
        return 0 if v.type != "Real" else 0.0
    return float(v.start) if v.type == "Real" else int(float(v.start))
