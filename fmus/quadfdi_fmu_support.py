"""The FMI 2.0 co-simulation slave around one component of ``components/`` (pythonfmu 0.7).

Each FMU ships this module in its ``resources/`` under a name of its own (``fmus/build.py``), next
to its own copy of the components package, so that neither another FMU nor a host that imported
``quadfdi`` can shadow it. A wrapper module (``quadfdi_plant.py``, ...) names the component; the
variables are registered here from the component's metadata:

* every value of the Params dataclass as a parameter (``base.param_names``: ``pos0[2]``,
  ``L[3,7]``), variability ``tunable`` where the field says ``tunable=True``, else ``fixed``;
* every ``INPUTS`` entry as an input with its start value, every ``OUTPUTS`` entry as an output
  (``initial="calculated"``); ``Var.type`` / metadata type "Integer" become FMI Integer.

Call order, FMI -> component::

    fmi2Instantiate             -> Cls(default params), inputs at their start values
    fmi2Set* (parameters)       -> stored; checked when the component is built
    fmi2EnterInitializationMode
    fmi2Set* / fmi2Get*         -> an output read rebuilds the component if parameters changed,
                                   then u = inputs, reset(), update_outputs()
    fmi2ExitInitializationMode  -> the same, and a bad parameter is an error
    fmi2DoStep(t, dt)           -> inputs and step size checked, step(t, dt)
    fmi2GetFMUstate / Set       -> component get_state()/set_state(), inputs, parameters, phase

Status codes. pythonfmu 0.7's native layer returns fmi2Fatal for any Python exception and
fmi2Discard for ``do_step`` returning False; it has no way to return fmi2Error. So a bad
parameter or FMU state logs its message (variable, value, allowed range) with fmi2Error status
and raises, which the host sees as fmi2Fatal; a bad input or step size logs with fmi2Error
status and returns fmi2Discard without advancing; any other exception logs with fmi2Fatal
status. Messages reach the host's logger only if it instantiated with loggingOn.
pythonfmu 0.7 also releases some Python references once too often; see :func:`hold_namespace`
and :func:`_survive_native_cleanup`.
"""
from __future__ import annotations

import ctypes
import functools
import importlib
import json
import math
import sys
from typing import Any

from pythonfmu import Fmi2Slave, Integer, Real
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

__all__ = ["ComponentSlave", "StateError", "STATE_FORMAT", "hold_namespace"]

#: version of the layout of ``_get_fmu_state``'s dict
STATE_FORMAT = 1

_INSTANTIATED, _INITIALIZING, _STEPPING = "instantiated", "initializing", "stepping"


class StateError(ValueError):
    """An FMU state that cannot be restored here; the message says why."""


def _incref(obj: Any) -> None:
    """Give ``obj`` one reference that nobody owns (see the two callers for why)."""
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    incref(obj)


def hold_namespace(namespace: dict) -> None:
    """Balance the reference pythonfmu 0.7 drops from the wrapper module's namespace.

    Each ``fmi2Instantiate`` runs pythonfmu's ``findClass``, which executes the wrapper module
    again in its ``__dict__`` and then releases that dict, a borrowed reference: after a few
    instances the module's namespace is freed (``NameError``, then a crash). The wrapper calls
    this from its module code, so each execution adds the reference its release takes; with a
    native layer that does not release it, the namespace lives until the process ends, as it
    would anyway.
    """
    _incref(namespace)


def _survive_native_cleanup(slave: Fmi2Slave) -> None:
    """Balance the references pythonfmu 0.7 drops twice after a Python exception.

    Its ``handle_py_exception`` releases the instance, its class and its log queue, and its
    destructor (``fmi2FreeInstance``) releases them again: without this, freeing an instance
    that failed touches freed memory. With a native layer that does not release twice, the cost
    is one leaked instance.
    """
    for obj in (slave, type(slave), slave.log_queue):
        _incref(obj)


def _guarded(method):
    """Log a callback's exception on the FMU logger before it reaches pythonfmu (fmi2Fatal)."""

    @functools.wraps(method)
    def call(self, *args):
        try:
            return method(self, *args)
        except Exception as exc:
            if isinstance(exc, getattr(self, "_errors", ())):
                self.log(f"{method.__name__}: {exc}", Fmi2Status.error)
            else:
                self.log(f"{method.__name__}: {type(exc).__name__}: {exc}", Fmi2Status.fatal)
            _survive_native_cleanup(self)
            raise

    return call


class ComponentSlave(Fmi2Slave):
    """One component as an FMI 2.0 co-simulation slave; see the module docstring.

    A wrapper sets ``component`` (the registry name, ``plant``) and ``components_package`` (the
    module name of its copy of ``components/``). The inputs' ranges come from the component's
    ``INPUTS`` (``Var.lo``/``Var.hi``); the component checks them, and they go into the model
    description as min/max.
    """

    component: str = ""
    components_package: str = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._base = importlib.import_module(f"{self.components_package}.base")
        self._errors = (self._base.ParameterError, self._base.InputError, StateError)
        self._cls = self._component_class()
        cls, base = self._cls, self._base
        doc = (sys.modules[cls.__module__].__doc__ or cls.__name__).strip()
        self.description = " ".join(doc.split("\n\n")[0].split())  # the first paragraph
        self._defaults = cls.default_params()
        self._p: dict[str, Any] = base.param_values(self._defaults)
        self._meta = base.param_meta(self._defaults)
        self._u: list = [v.start for v in cls.INPUTS]
        self._ranges = [(v.name, v.lo, v.hi) for v in cls.INPUTS
                        if math.isfinite(v.lo) or math.isfinite(v.hi)]
        self._phase = _INSTANTIATED
        self._c = self._build(self._p)
        self._built_p = dict(self._p)
        self._stale_params = False   # parameters changed since the component was built
        self._stale_outputs = True   # inputs changed since the outputs were computed
        self._retune = False         # a tunable parameter changed while stepping
        self._register()

    # --- variables -----------------------------------------------------------------------
    def _component_class(self) -> type:
        return importlib.import_module(self.components_package).component_class(self.component)

    def _register(self) -> None:
        # value reference -> index into u / y, for the batched accessors below
        self._in_ix: dict[int, int] = {}
        self._out_ix: dict[int, int] = {}
        for i, v in enumerate(self._cls.INPUTS):
            self._in_ix[len(self.vars)] = i
            kind = Integer if v.type == "Integer" else Real
            self.register_variable(kind(
                v.name, causality=Fmi2Causality.input, description=v.description,
                variability=(Fmi2Variability.discrete if v.type == "Integer"
                             else Fmi2Variability.continuous),
                getter=self._input_getter(i),
                setter=self._input_setter(i)))
        for i, v in enumerate(self._cls.OUTPUTS):
            self._out_ix[len(self.vars)] = i
            kind = Integer if v.type == "Integer" else Real
            self.register_variable(kind(
                v.name, causality=Fmi2Causality.output, description=v.description,
                initial=Fmi2Initial.calculated,
                variability=(Fmi2Variability.discrete if v.type == "Integer"
                             else Fmi2Variability.continuous),
                getter=self._output_getter(i)))
        for name, meta in self._meta.items():
            kind = Integer if meta.get("type") == "Integer" else Real
            self.register_variable(kind(
                name, causality=Fmi2Causality.parameter, description=meta.get("doc"),
                variability=(Fmi2Variability.tunable if meta.get("tunable")
                             else Fmi2Variability.fixed),
                getter=self._param_getter(name), setter=self._param_setter(name)))

    # While stepping, inputs and outputs are plain list entries: read and write them in one
    # comprehension instead of pythonfmu's per-variable getter/setter calls (half of an FMU's
    # cost at 1 ms). Anything else (parameters, initialization, a wrong type) takes the
    # general path of pythonfmu, which also reports errors.
    def _fast_get(self, vrs, cast):
        """Outputs while stepping, or None for anything the general path must handle."""
        if self._phase == _STEPPING:
            y, ix = self._c.y, self._out_ix
            try:
                return [cast(y[ix[vr]]) for vr in vrs]
            except KeyError:
                pass
        return None

    def _fast_set(self, vrs, values) -> bool:
        """Inputs while stepping; False when the general path must handle the call."""
        ix = self._in_ix
        if self._phase != _STEPPING or not all(vr in ix for vr in vrs):
            return False
        u = self._u
        for vr, value in zip(vrs, values):
            u[ix[vr]] = value
        self._stale_outputs = True
        return True

    def get_real(self, vrs):
        got = self._fast_get(vrs, float)
        return got if got is not None else super().get_real(vrs)

    def get_integer(self, vrs):
        got = self._fast_get(vrs, int)
        return got if got is not None else super().get_integer(vrs)

    def set_real(self, vrs, values):
        if not self._fast_set(vrs, values):
            super().set_real(vrs, values)

    def set_integer(self, vrs, values):
        if not self._fast_set(vrs, values):
            super().set_integer(vrs, values)

    def _input_getter(self, i: int):
        return lambda: self._u[i]

    def _input_setter(self, i: int):
        def set_input(value):
            self._u[i] = value
            self._stale_outputs = True
        return set_input

    def _output_getter(self, i: int):
        def get_output():
            if self._phase != _STEPPING and (self._stale_params or self._stale_outputs):
                self._refresh(strict=False)
            return self._c.y[i]
        return get_output

    def _param_getter(self, name: str):
        return lambda: self._p[name]

    def _param_setter(self, name: str):
        tunable = bool(self._meta[name].get("tunable"))

        def set_param(value):
            if self._phase == _STEPPING and not tunable:
                self.log(f"parameter {self._cls.NAME}.{name} is fixed: it can be set only before "
                         f"fmi2ExitInitializationMode; {value!r} ignored", Fmi2Status.error)
                return
            self._p[name] = value
            if self._phase == _STEPPING:
                self._retune = True
            else:
                self._stale_params = True
        return set_param

    def variable_metadata(self) -> dict[str, dict]:
        """``{FMI name: {unit, min, max, start, description}}`` for the post-build step."""
        out: dict[str, dict] = {}
        for v in self._cls.INPUTS:
            out[v.name] = {"unit": v.unit or None, "start": v.start, "description": v.description}
        for v in self._cls.OUTPUTS:
            out[v.name] = {"unit": v.unit or None, "description": v.description}
        for name, lo, hi in self._ranges:
            out[name].update(min=lo if math.isfinite(lo) else None,
                             max=hi if math.isfinite(hi) else None)
        for name, meta in self._meta.items():
            out[name] = {"unit": meta.get("unit") or None, "min": meta.get("lo"),
                         "max": meta.get("hi"), "start": self._p[name],
                         "description": meta.get("doc")}
        return out

    # --- component life cycle ------------------------------------------------------------
    def _build(self, values: dict[str, Any]):
        """The component for these parameter values; ParameterError if one is not allowed."""
        return self._cls(self._base.with_values(self._defaults, values))

    def _refresh(self, strict: bool) -> None:
        """Initial state and outputs from the present parameters and inputs (eq. to reset)."""
        if self._stale_params:
            try:
                c = self._build(self._p)
            except self._errors:
                if strict:
                    raise
                return  # reported at fmi2ExitInitializationMode
            self._c, self._built_p, self._stale_params = c, dict(self._p), False
        c = self._c
        c.u[:] = self._u
        c.reset()
        c.update_outputs()
        self._stale_outputs = False

    @_guarded
    def enter_initialization_mode(self):
        self._phase = _INITIALIZING

    @_guarded
    def exit_initialization_mode(self):
        self._refresh(strict=True)
        self._phase = _STEPPING

    @_guarded
    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._phase != _STEPPING:
            self.log("fmi2DoStep before fmi2ExitInitializationMode", Fmi2Status.error)
            return False
        if not (math.isfinite(step_size) and step_size > 0.0):
            self.log(f"communication step size = {step_size!r} is not allowed: a finite number "
                     "> 0", Fmi2Status.error)
            return False
        if self._retune and not self._apply_tuned():
            return False
        c = self._c
        held = list(c.u)
        c.u[:] = self._u
        try:
            c.check_inputs()
            c.step(current_time, step_size)
        except self._errors as exc:
            c.u[:] = held
            self.log(str(exc), Fmi2Status.error)
            return False
        return True

    def _apply_tuned(self) -> bool:
        """Rebuild the component with changed tunable parameters, keeping its state."""
        try:
            c = self._build(self._p)
        except self._errors as exc:
            self.log(f"{exc}; the previous values are kept", Fmi2Status.error)
            self._p = dict(self._built_p)
            self._retune = False
            return False
        c.u[:] = self._c.u
        c.set_state(self._c.get_state())
        self._c, self._built_p, self._retune = c, dict(self._p), False
        return True

    # --- FMU state -----------------------------------------------------------------------
    @_guarded
    def _get_fmu_state(self) -> dict:
        state = {
            "format": STATE_FORMAT, "component": self._cls.NAME, "phase": self._phase,
            "parameters": self._p, "built_parameters": self._built_p, "inputs": self._u,
            "stale_params": self._stale_params, "stale_outputs": self._stale_outputs,
            "retune": self._retune, "state": self._c.get_state(),
        }
        # a deep copy through JSON: the saved state is exactly what serialization restores
        return json.loads(json.dumps(state))

    @_guarded
    def _set_fmu_state(self, state: dict):
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT \
                or state.get("component") != self._cls.NAME:
            what = state.get("error") if isinstance(state, dict) and "error" in state else \
                f"not a {self._cls.NAME} FMU state of format {STATE_FORMAT}"
            raise StateError(f"cannot restore the FMU state: {what}")
        built = dict(state["built_parameters"])
        if built != self._built_p:
            self._c = self._build(built)
            self._built_p = built
        self._p = dict(state["parameters"])
        self._u[:] = state["inputs"]
        self._phase = state["phase"]
        self._stale_params = bool(state["stale_params"])
        self._stale_outputs = bool(state["stale_outputs"])
        self._retune = bool(state["retune"])
        self._c.set_state(state["state"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict:
        # called on the class, where an exception cannot be balanced: report it at set time
        try:
            return json.loads(state.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            return {"format": None, "error": f"serialized state is not valid JSON ({exc})"}


# every callback pythonfmu forwards: an exception in one of them must be logged and balanced
for _name in ("setup_experiment", "terminate", "get_integer", "get_real", "get_boolean",
              "get_string", "set_integer", "set_real", "set_boolean", "set_string"):
    setattr(ComponentSlave, _name, _guarded(getattr(ComponentSlave, _name)))
del _name
