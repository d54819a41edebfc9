"""The FMI 2.0 co-simulation adapter of one component (pythonfmu 0.7).

Each FMU ships this module in its ``resources/`` inside a package of its own
(``quadfdi_fmu_<tag>``, :mod:`.build`), next to its own copy of the components package, so that
neither another FMU nor a host that imported ``quadfdi`` can shadow it. The wrapper module that
the build writes per component names the component; the variables are registered here from the
component's metadata:

* every value of the Params dataclass as a parameter (``params.param_names``: ``pos0[2]``,
  ``L[3,7]``), variability ``tunable`` where the field says ``tunable=True``, else ``fixed``;
* every ``INPUTS`` entry as an input with its start value, every ``OUTPUTS`` entry as an output
  (``initial="calculated"``); ``Var.type`` / metadata type "Integer" become FMI Integer.

The life cycle is the components' own :class:`Instance` (``components/instance.py``), the same
state machine the in-process engine runs; FMI calls map onto it::

    fmi2Instantiate             -> Instance(component class), inputs at their start values
    fmi2Set* (parameters)       -> set_parameter: stored; checked when the component is built
    fmi2EnterInitializationMode -> enter_initialization
    fmi2Set* / fmi2Get*         -> set_input / outputs (rebuilds and resets as needed)
    fmi2ExitInitializationMode  -> exit_initialization: a bad parameter is an error
    fmi2DoStep(t, dt)           -> do_step: inputs and step size checked, then the step
    fmi2GetFMUstate / Set       -> get_state / set_state

Status codes: see :mod:`.pythonfmu07`. A bad parameter or FMU state logs its message (variable,
value, allowed range) with fmi2Error status and raises (pythonfmu: fmi2Fatal); a bad input or
step size logs with fmi2Error status and returns False without advancing (pythonfmu:
fmi2Discard); a fixed parameter set while stepping logs with fmi2Error status and is ignored.
The native layer returns fmi2Error for each of these. Messages reach the host's logger only if
it instantiated with loggingOn.
"""
from __future__ import annotations

import importlib
import json
import math
import operator
import sys
from array import array

import pythonfmu
from pythonfmu import Fmi2Slave, Integer, Real
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

from .pythonfmu07 import check_version, guarded, hold_namespace

__all__ = ["ComponentSlave", "hold_namespace"]

check_version(pythonfmu.__version__)


class ComponentSlave(Fmi2Slave):
    """One component as an FMI 2.0 co-simulation slave; see the module docstring.

    A wrapper sets ``component`` (the registry name, ``plant``) and ``components_package`` (the
    module name of its copy of ``components/``).
    """

    component: str = ""
    components_package: str = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        pkg = self.components_package
        errors = importlib.import_module(f"{pkg}.errors")
        self._instance_mod = importlib.import_module(f"{pkg}.instance")
        self._errors = (errors.QuadfdiError,)
        self._stepping = self._instance_mod.STEPPING
        self._cls = self._component_class()
        doc = (sys.modules[self._cls.__module__].__doc__ or self._cls.__name__).strip()
        self.description = " ".join(doc.split("\n\n")[0].split())  # the first paragraph
        self._inst = self._instance_mod.Instance(self._cls)
        self._register()
        self._lane_arrays: tuple = ()
        self._lane_failed: BaseException | None = None  # a lane step's exception, for do_step
        # the native layer's direct lane takes the new slave from here (fmus/native/
        # quadfdi_fmi2.c, "the direct lane"); in any other host nobody reads it
        sys._quadfdi_fmu_slave = self

    # --- variables -----------------------------------------------------------------------
    def _component_class(self) -> type:
        return importlib.import_module(self.components_package).component_class(self.component)

    def _register(self) -> None:
        # value reference -> index into u / y, for the batched accessors below
        self._pickers: dict = {}   # cast -> (value references, picker of y)
        self._placers = None       # (value references, indices into u)
        self._in_ix: dict[int, int] = {}
        self._out_ix: dict[int, int] = {}
        for i, v in enumerate(self._cls.INPUTS):
            self._in_ix[len(self.vars)] = i
            kind = Integer if v.type == "Integer" else Real
            self.register_variable(kind(
                v.name, causality=Fmi2Causality.input, description=v.description,
                variability=(Fmi2Variability.discrete if v.type == "Integer"
                             else Fmi2Variability.continuous),
                getter=self._input_getter(i), setter=self._input_setter(i)))
        for i, v in enumerate(self._cls.OUTPUTS):
            self._out_ix[len(self.vars)] = i
            kind = Integer if v.type == "Integer" else Real
            self.register_variable(kind(
                v.name, causality=Fmi2Causality.output, description=v.description,
                initial=Fmi2Initial.calculated,
                variability=(Fmi2Variability.discrete if v.type == "Integer"
                             else Fmi2Variability.continuous),
                getter=self._output_getter(i)))
        for name, meta in self._inst.meta.items():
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
        """Outputs while stepping, or None for anything the general path must handle. The
        index picker of the last value-reference list of each type is kept: a host asks for the
        same list every step."""
        inst = self._inst
        if inst.phase != self._stepping:
            return None
        last = self._pickers.get(cast)
        if last is None or last[0] != vrs:
            try:
                idx = [self._out_ix[vr] for vr in vrs]
            except KeyError:
                return None
            last = self._pickers[cast] = (list(vrs), _picker(idx))
        got = last[1](inst.component.y)
        # pythonfmu reads a list; its PyFloat_AsDouble takes an int as well, an Integer
        # output must be an int
        return list(got) if cast is float else [int(v) for v in got]

    def _fast_set(self, vrs, values) -> bool:
        """Inputs while stepping; False when the general path must handle the call."""
        inst = self._inst
        if inst.phase != self._stepping:
            return False
        last = self._placers
        if last is None or last[0] != vrs:
            ix = self._in_ix
            if not all(vr in ix for vr in vrs):
                return False
            last = self._placers = (list(vrs), [ix[vr] for vr in vrs])
        u = inst.u
        for i, value in zip(last[1], values):
            u[i] = value
        inst.stale_outputs = True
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

    # --- the direct lane of the native layer ---------------------------------------------
    # While stepping, the native layer keeps the inputs and outputs in arrays shared with this
    # slave: fmi2Set/Get of inputs and outputs are copies in C, fmi2DoStep calls _lane_step.
    # The arrays hold the same doubles (and C ints) as u and y; an input array mirrors u
    # (filled at opening, pulled after every call that goes through pythonfmu's layer).
    def _lane_open(self):
        """Open the lane (native fmi2ExitInitializationMode): ``(n_map, address, value
        references)`` for the real inputs, integer inputs, real outputs and integer outputs, as
        one flat tuple; None when not stepping."""
        if self._inst.phase != self._stepping:
            return None
        kinds = []
        for vars_, ix in ((self._cls.INPUTS, self._in_ix), (self._cls.OUTPUTS, self._out_ix)):
            for integer in (False, True):
                pairs = sorted((i, vr) for vr, i in ix.items()
                               if (vars_[i].type == "Integer") == integer)
                kinds.append(([i for i, _ in pairs], [vr for _, vr in pairs], integer))
        arrays = tuple(array("i" if integer else "d", [0] * len(idx)) for idx, _, integer in kinds)
        self._lane_arrays = arrays
        (self._lane_rin_ix, _, _), (self._lane_iin_ix, _, _) = kinds[0], kinds[1]
        self._lane_rin_runs = _runs(kinds[0][0])
        self._lane_rout_runs = _runs(kinds[2][0])
        self._lane_ipick = _picker(kinds[3][0]) if kinds[3][0] else None
        out: list = [len(self.vars)]
        for (idx, vrs, _), arr in zip(kinds, arrays):
            out += [arr.buffer_info()[0] if idx else 0, tuple(vrs)]
        self._lane_pull()
        return tuple(out)

    def _lane_sync(self) -> bool:
        """The inputs written into the lane's arrays, into u (as fmi2Set* would)."""
        rin, iin = self._lane_arrays[0], self._lane_arrays[1]
        u = self._inst.u
        for in_u, in_array in self._lane_rin_runs:
            u[in_u] = rin[in_array]
        for i, v in zip(self._lane_iin_ix, iin):
            u[i] = v
        self._inst.stale_outputs = True
        return True

    def _lane_pull(self) -> bool:
        """u into the input arrays (after a call through pythonfmu's layer); False once the
        instance is no longer stepping, which closes the lane."""
        if self._inst.phase != self._stepping:
            return False
        rin, iin = self._lane_arrays[0], self._lane_arrays[1]
        u = self._inst.u
        rin[:] = array("d", [u[i] for i in self._lane_rin_ix])
        iin[:] = array("i", [int(u[i]) for i in self._lane_iin_ix])
        return True

    def _lane_step(self, current_time: float, step_size: float, dirty: int) -> int:
        """One fmi2DoStep through the lane. 0: done, outputs in their arrays. 2: done, but the
        outputs could not be copied (the layer reads them through pythonfmu's). 1: refused and
        not advanced (an input or step size the instance does not take, or not stepping): the
        layer makes the step through pythonfmu's layer, which logs why and gives the status.
        3: failed while stepping: the layer calls pythonfmu's fmi2DoStep, and ``do_step``
        reports this exception instead of stepping again."""
        if dirty:
            self._lane_sync()
        inst = self._inst
        if inst.phase != self._stepping:
            return 1
        try:
            inst.do_step(current_time, step_size)
        except self._errors:
            return 1   # the instance checked before stepping: nothing advanced
        except Exception as exc:  # noqa: BLE001 - reported by do_step, see above
            self._lane_failed = exc
            return 3
        try:
            y = inst.component.y
            arrays = self._lane_arrays
            rout = arrays[2]
            for in_y, in_array in self._lane_rout_runs:
                rout[in_array] = array("d", y[in_y])
            if self._lane_ipick is not None:
                arrays[3][:] = array("i", [int(v) for v in self._lane_ipick(y)])
        except Exception:  # noqa: BLE001 - a value the arrays cannot hold: read it the long way
            return 2
        return 0

    def _input_getter(self, i: int):
        return lambda: self._inst.u[i]

    def _input_setter(self, i: int):
        return lambda value: self._inst.set_input(i, value)

    def _output_getter(self, i: int):
        return lambda: self._inst.outputs()[i]

    def _param_getter(self, name: str):
        return lambda: self._inst.values[name]

    def _param_setter(self, name: str):
        def set_param(value):
            if not self._inst.set_parameter(name, value):
                self.log(f"parameter {self._cls.NAME}.{name} is fixed: it can be set only before "
                         f"fmi2ExitInitializationMode; {value!r} ignored", Fmi2Status.error)
        return set_param

    def variable_metadata(self) -> dict[str, dict]:
        """``{FMI name: {unit, min, max, start, description}}`` for the post-build step; an
        output also has ``initial_dependencies`` (the inputs and parameters it depends on in
        Initialization Mode, or None for all of them) from the component's declaration."""
        interface = importlib.import_module(f"{self.components_package}.interface")
        depends = interface.initial_dependencies(self._cls)
        out: dict[str, dict] = {}
        for v in self._cls.INPUTS:
            out[v.name] = {"unit": v.unit or None, "start": v.start, "description": v.description}
            if math.isfinite(v.lo) or math.isfinite(v.hi):
                out[v.name].update(min=v.lo if math.isfinite(v.lo) else None,
                                   max=v.hi if math.isfinite(v.hi) else None)
        for v in self._cls.OUTPUTS:
            out[v.name] = {"unit": v.unit or None, "description": v.description,
                           "initial_dependencies": depends[v.name]}
        for name, meta in self._inst.meta.items():
            out[name] = {"unit": meta.get("unit") or None, "min": meta.get("lo"),
                         "max": meta.get("hi"), "start": self._inst.values[name],
                         "description": meta.get("doc")}
        return out

    # --- life cycle ------------------------------------------------------------------------
    @guarded
    def enter_initialization_mode(self):
        self._inst.enter_initialization()

    @guarded
    def exit_initialization_mode(self):
        self._inst.exit_initialization()

    @guarded
    def do_step(self, current_time: float, step_size: float) -> bool:
        failed, self._lane_failed = self._lane_failed, None
        if failed is not None:  # the lane's step failed part-way: report it, do not step again
            raise failed
        try:
            self._inst.do_step(current_time, step_size)
        except self._errors as exc:
            self.log(str(exc), Fmi2Status.error)
            return False
        return True

    # --- FMU state -----------------------------------------------------------------------
    @guarded
    def _get_fmu_state(self) -> dict:
        return self._inst.get_state()

    @guarded
    def _set_fmu_state(self, state: dict):
        self._inst.set_state(state)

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


def _runs(idx: list[int]) -> list[tuple[slice, slice]]:
    """``idx`` (increasing) as runs of consecutive indices: ``(slice of idx's values, slice of
    positions in idx)`` each, so that ``a[positions] = b[values]`` copies a run at C speed."""
    runs: list[tuple[slice, slice]] = []
    start = 0
    for k in range(1, len(idx) + 1):
        if k == len(idx) or idx[k] != idx[k - 1] + 1:
            runs.append((slice(idx[start], idx[k - 1] + 1), slice(start, k)))
            start = k
    return runs


def _picker(idx: list[int]):
    """A function of a list giving the items at ``idx`` as a sequence, picked in C."""
    if len(idx) == 1:
        i = idx[0]
        return lambda y: (y[i],)
    if not idx:
        return lambda y: ()
    return operator.itemgetter(*idx)


# every callback pythonfmu forwards: an exception in one of them must be logged and balanced
for _name in ("setup_experiment", "terminate", "get_integer", "get_real", "get_boolean",
              "get_string", "set_integer", "set_real", "set_boolean", "set_string"):
    setattr(ComponentSlave, _name, guarded(getattr(ComponentSlave, _name)))
del _name
