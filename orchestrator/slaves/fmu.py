"""An FMI 2.0 co-simulation FMU as a slave of the master, over fmpy's ``FMU2Slave``.

Same interface and call order as :class:`.inprocess.InProcessSlave` (see :mod:`.base`). The
variables are the model description's (:class:`..system.variables.VariableTable`); each FMI type
is read and written with its own call: ``fmi2Get/SetReal`` (Real), ``...Integer`` (Integer and
Enumeration, as the standard says), ``...Boolean`` (Boolean; Python ``bool`` on this side) and
``...String`` (String; Python ``str``, UTF-8). Values go through preallocated ctypes arrays and
fmpy's raw FMI functions, one call per type and batch: fmpy's convenience methods build new
arrays on every call, which costs more than the FMU's own step at 1 ms.

Every log message of the instance is kept; a call that returns fmi2Error, fmi2Discard or
fmi2Fatal raises :class:`..errors.SlaveError` naming the FMU, the call, the time of the step it
belongs to and the FMU's messages (every status goes through :meth:`FmuSlave._check`). The one
exception is the FMU's request to stop: fmi2DoStep returning fmi2Discard with
``fmi2GetBooleanStatus(fmi2Terminated)`` true, and no message of status error or fatal logged
in that step, raises :class:`..errors.TerminationRequested`, which the master turns into a
completed run. The condition on the log is needed because pythonfmu 0.7 reports
fmi2Terminated after every discarded step, also when its model refused an input (our FMUs
log that refusal as an error).
"""
from __future__ import annotations

import ctypes
import operator
import shutil
from pathlib import Path
from typing import Any, Sequence

from ..errors import SlaveError, TerminationRequested
from ..system.variables import VariableTable
from .base import Slave
from .unpacked import model_description, unpack

__all__ = ["FmuSlave"]

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
# the FMI call family of each type (Enumeration goes through the Integer calls)
_CALL = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
         "String": "String"}
_FAMILIES = ("Real", "Integer", "Boolean", "String")
_FMI2_TERMINATED = 3  # fmi2StatusKind fmi2Terminated
_FMI2_LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind fmi2LastSuccessfulTime


class FmuSlave(Slave):
    """One instance of the FMU at ``path`` named ``name``; ``parameters`` (``{fmi_name:
    value}``) are set after fmi2SetupExperiment, before initialization."""

    def __init__(self, name: str, path: str | Path, parameters: dict[str, Any] | None = None):
        from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2String,
                               fmi2ValueReference)
        from fmpy.fmi1 import calloc, free

        self.name = name
        self.path = Path(path)
        self._unzip = None
        self._shared = False  # unpacked in the cache (kept) or for this instance (removed)
        self._fmu = None
        self.messages: list[str] = []
        self._params = dict(parameters or {})
        folder, self._shared = unpack(self.path, name)
        self._unzip = str(folder)
        md = model_description(self.path, folder, self._shared)
        if self._shared and md.coSimulation.canBeInstantiatedOnlyOncePerProcess:
            folder, self._shared = unpack(self.path, name, private=True)  # a copy of its own
            self._unzip = str(folder)
        self.table = VariableTable.of_model_description(md, self.path)
        self._vars = self.table.variables
        ins = [v for v in self._vars.values() if v.causality == "input"]
        outs = [v for v in self._vars.values() if v.causality == "output"]
        self.input_names = tuple(v.name for v in ins)
        self.output_names = tuple(v.name for v in outs)
        self.input_types = tuple(v.type for v in ins)
        self.output_types = tuple(v.type for v in outs)
        self.input_starts = tuple(_start(v) for v in ins)
        self._in_vr = [v.value_reference for v in ins]
        self._vr_t = fmi2ValueReference
        self._ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean,
                       "String": fmi2String}
        # output batches, one per FMI call family: (family, positions, vr array, value array)
        self._out_batches = []
        order: list[int] = []
        for fam in _FAMILIES:
            pos = [i for i, v in enumerate(outs) if _CALL[v.type] == fam]
            if pos:
                self._out_batches.append(
                    (fam, pos, (fmi2ValueReference * len(pos))(*[outs[i].value_reference
                                                                 for i in pos]),
                     (self._ctype[fam] * len(pos))()))
                order += pos
        # the values of all batches, concatenated, put back into output order by one permutation
        where = {i: n for n, i in enumerate(order)}
        self._out_perm = [where[i] for i in range(len(outs))]
        # one C-level pick for the permutation (None: already in output order)
        self._out_pick = (None if self._out_perm == sorted(self._out_perm)
                          else _picker(self._out_perm))
        self._out_plain = all(b[0] in ("Real", "Integer") for b in self._out_batches)
        self._set_cache: dict[tuple, list] = {}

        # messages of status error or fatal so far, in a C long: the master's compiled step
        # (orchestrator/_kernel.c) reads it before each fmi2DoStep, as do_step does
        self._errors = (ctypes.c_long * 1)()

        def logger(env, instance, status, category, message):
            text = message.decode("utf-8", "replace") if message else ""
            self.messages.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}")
            if status in (3, 4):
                self._errors[0] += 1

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
        self._get = {fam: f[f"fmi2Get{fam}"] for fam in _FAMILIES}
        self._set = {fam: f[f"fmi2Set{fam}"] for fam in _FAMILIES}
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
        self._bind_hot()
        self._check("fmi2SetupExperiment",
                    self._raw["fmi2SetupExperiment"](self._fmu.component, 0, 0.0, start, 1, stop))
        if self._params:
            self.set_parameters(self._params)

    def _bind_hot(self) -> None:
        """The calls of every step without fmpy's argtypes: ctypes converts each argument
        through its argtypes entry (0.5 of a call's 1 us here); these take the component
        handle, the counts and the times as ctypes values made once (the times per step)."""
        dll = self._fmu.dll

        def bare(name):
            fn = dll[name]  # a new function object: fmpy's own keeps its argtypes
            fn.restype = ctypes.c_int
            fn.argtypes = None
            return fn

        self._cp = ctypes.c_void_p(self._fmu.component)
        self._bare_get = {fam: bare(f"fmi2Get{fam}") for fam in _FAMILIES}
        self._bare_set = {fam: bare(f"fmi2Set{fam}") for fam in _FAMILIES}
        self._bare_do_step = bare("fmi2DoStep")
        self._out_hot = [(fam, pos, vr, val, self._bare_get[fam], ctypes.c_size_t(len(pos)))
                         for fam, pos, vr, val in self._out_batches]
        self._set_cache.clear()

    def set_parameters(self, values: dict[str, Any]) -> None:
        batches: dict[str, list] = {}
        for name, value in values.items():
            var = self._vars.get(name)
            if var is None:
                raise SlaveError(self.name, None, f"no variable {name!r} in {self.path.name}")
            batches.setdefault(_CALL[var.type], []).append((var.value_reference, value))
        c = self._fmu.component
        for fam in _FAMILIES:
            items = batches.get(fam)
            if items:
                vr = (self._vr_t * len(items))(*[r for r, _ in items])
                val = (self._ctype[fam] * len(items))(*[_to_c(fam, v) for _, v in items])
                self._check(f"fmi2Set{fam} (parameters)", self._set[fam](c, vr, len(items), val))

    def enter_initialization(self) -> None:
        self._check("fmi2EnterInitializationMode",
                    self._raw["fmi2EnterInitializationMode"](self._fmu.component))

    def exit_initialization(self) -> None:
        self._check("fmi2ExitInitializationMode",
                    self._raw["fmi2ExitInitializationMode"](self._fmu.component))

    def _plan(self, indices: Sequence[int]) -> list:
        plan = []
        for fam in _FAMILIES:
            pos = [n for n, i in enumerate(indices) if _CALL[self.input_types[i]] == fam]
            if pos:
                plan.append((fam, pos, (self._vr_t * len(pos))(*[self._in_vr[indices[n]]
                                                                 for n in pos]),
                             (self._ctype[fam] * len(pos))(), self._bare_set[fam],
                             None if len(pos) == len(indices) else _picker(pos),
                             ctypes.c_size_t(len(pos))))
        return plan

    def set_inputs(self, indices: Sequence[int], values: Sequence[Any]) -> None:
        key = tuple(indices)
        plan = self._set_cache.get(key)
        if plan is None:
            plan = self._set_cache[key] = self._plan(indices)
        c = self._cp
        for fam, pos, vr, val, setter, pick, count in plan:
            if fam == "Real":
                try:  # the common case: reals (or ints), picked in C
                    val[:] = values if pick is None else pick(values)
                except (TypeError, ValueError):
                    val[:] = [float(values[n]) for n in pos]
            elif fam == "Integer":
                try:  # ints as they are; a float (a scenario's 1.0) is rounded below
                    val[:] = values if pick is None else pick(values)
                except (TypeError, ValueError):
                    val[:] = [int(round(values[n])) for n in pos]
            else:
                val[:] = [_to_c(fam, values[n]) for n in pos]
            st = setter(c, vr, count, val)
            if st > 1:
                self._check(f"fmi2Set{fam}", st)

    def get_all_outputs(self) -> list:
        c = self._cp
        both: list = []
        if self._out_plain:  # the common case, reals and integers: values as they are
            for fam, pos, vr, val, getter, count in self._out_hot:
                st = getter(c, vr, count, val)
                if st > 1:
                    self._check(f"fmi2Get{fam}", st)
                both += val[:]
            return both if self._out_pick is None else list(self._out_pick(both))
        for fam, pos, vr, val, getter, count in self._out_hot:
            st = getter(c, vr, count, val)
            if st > 1:
                self._check(f"fmi2Get{fam}", st)
            if fam == "Boolean":
                both += [v != 0 for v in val]
            elif fam == "String":
                both += [(v or b"").decode("utf-8", "replace") for v in val]
            else:
                both += val[:]
        return [both[j] for j in self._out_perm]

    # --- what the master's compiled Jacobi step takes (orchestrator/kernel.py) --------------
    def kernel_spec(self) -> tuple | None:
        """This instance for ``orchestrator/_kernel.c``: the addresses of its component, of
        fmi2DoStep, fmi2GetReal, fmi2GetInteger, fmi2SetReal, fmi2SetInteger and of its error
        count, its real and integer output value references (the batches of
        :meth:`get_all_outputs`, in their order) and each output's position among them. None
        before setup or when an output is a Boolean or a String (the kernel moves reals and
        integers only)."""
        if not (self._instantiated and self._out_plain):
            return None
        dll = self._fmu.dll
        fam = {b[0]: list(b[2]) for b in self._out_batches}
        return (self._cp.value, *(ctypes.cast(dll[f"fmi2{n}"], ctypes.c_void_p).value
                                  for n in ("DoStep", "GetReal", "GetInteger", "SetReal",
                                            "SetInteger")),
                ctypes.addressof(self._errors), fam.get("Real", []), fam.get("Integer", []),
                list(self._out_perm))

    def kernel_inputs(self, indices: Sequence[int]) -> tuple | None:
        """The batches :meth:`set_inputs` makes for ``indices``: ``(real value references,
        their positions in indices, integer value references, their positions)``; None when one
        of them is a Boolean or a String."""
        if not self._instantiated:
            return None
        got = {"Real": ([], []), "Integer": ([], [])}
        for fam, pos, vr, *_ in self._plan(indices):
            if fam not in got:
                return None
            got[fam] = (list(vr), list(pos))
        return (*got["Real"], *got["Integer"])

    def get_outputs(self, indices: Sequence[int]) -> list:
        out = self.get_all_outputs()
        return [out[i] for i in indices]

    def do_step(self, t: float, dt: float) -> None:
        self._t = t
        errors = self._errors[0]
        st = self._bare_do_step(self._cp, _c_double(t), _c_double(dt), 1)
        if st > 1:
            self.step_failed(t, dt, st, errors)

    def step_failed(self, t: float, dt: float, st: int, errors: int) -> None:
        """Raise for fmi2DoStep(t, dt) having returned ``st`` > fmi2Warning, ``errors`` being
        the count of error messages before the call: :class:`TerminationRequested` for the
        FMU's request to stop (see the module docstring), else :class:`SlaveError`."""
        self._t = t
        if st == 2 and self._errors[0] == errors and self._terminated():
            last = self._last_successful_time()
            msg = "; ".join(self.messages[-5:])
            # the step counts when the FMU reached its end (to a nanosecond, the clock)
            done = last is not None and abs(last - (t + dt)) <= 1e-9
            raise TerminationRequested(
                self.name, t, "fmi2DoStep returned fmi2Discard and fmi2GetBooleanStatus("
                "fmi2Terminated) is true" + (f" (last successful time {last:.9g} s)"
                                             if last is not None else "")
                + (f": {msg}" if msg else ""), step_completed=done)
        self._check("fmi2DoStep", st)

    def _terminated(self) -> bool:
        value = self._ctype["Boolean"](0)
        st = self._raw["fmi2GetBooleanStatus"](self._fmu.component, _FMI2_TERMINATED,
                                               ctypes.byref(value))
        return st <= 1 and bool(value.value)

    def _last_successful_time(self) -> float | None:
        value = self._ctype["Real"](0.0)
        st = self._raw["fmi2GetRealStatus"](self._fmu.component, _FMI2_LAST_SUCCESSFUL_TIME,
                                            ctypes.byref(value))
        return value.value if st <= 1 else None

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
        """Terminate and free the instance and its own unpacked files (not the cache's, see
        :mod:`.unpacked`); never raises."""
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
        if self._unzip is not None and not self._shared:
            shutil.rmtree(self._unzip, ignore_errors=True)

    def __del__(self):  # pragma: no cover - safety net; the master calls terminate()
        try:
            self.terminate()
        except Exception:
            pass


def _start(v) -> Any:
    """An input's start value in the slaves' form (the type's zero when none is declared)."""
    if v.start is not None:
        return v.start
    return {"Real": 0.0, "Boolean": False, "String": ""}.get(v.type, 0)


def _to_c(family: str, value: Any) -> Any:
    """``value`` as the ctypes value of the FMI call family."""
    if family == "Real":
        return float(value)
    if family == "Integer":
        return int(round(value))
    if family == "Boolean":
        return 1 if value else 0
    return str(value).encode("utf-8")


_c_double = ctypes.c_double


def _picker(idx: list[int]):
    """A function of a sequence giving the items at ``idx`` as a sequence, picked in C."""
    if len(idx) == 1:
        i = idx[0]
        return lambda seq: (seq[i],)
    return operator.itemgetter(*idx)
