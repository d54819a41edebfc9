"""One component driven through the FMI 2.0 co-simulation life cycle.

:class:`Instance` is the one state machine behind both ways a component runs: the in-process
slave of the orchestrator and the FMU adapter of ``fmus/`` map their calls onto it, so the two
engines initialize, step, retune and save a component the same way. Call order::

    i = Instance(Component, params)     # instantiate: default (or given) parameters, start inputs
    i.set_parameter(name, value)        # any number of times; checked when the component is built
    i.enter_initialization()
    i.set_input(k, v) / i.outputs()     # an output read rebuilds the component if parameters
                                        #   changed, then u = inputs, reset(), update_outputs()
    i.exit_initialization()             # the same, and a bad parameter raises ParameterError
    loop:
        i.set_input(k, v)               # inputs at t
        i.do_step(t, dt)                # inputs and step checked, then Component.step(t, dt)
        i.outputs()                     # outputs at t + dt
    s = i.get_state(); i.set_state(s)   # everything above, JSON-serializable

While stepping, ``set_parameter`` of a ``tunable`` parameter is applied before the next step,
keeping the component's state; a ``fixed`` one is refused (returns False).
"""
from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from .errors import LifecycleError, ParameterError, QuadfdiError, StateError, StepError
from .params import param_meta, param_values, with_values

__all__ = ["Instance", "STATE_FORMAT", "INSTANTIATED", "INITIALIZING", "STEPPING"]

#: version of the layout of :meth:`Instance.get_state`'s dict
STATE_FORMAT = 1
INSTANTIATED, INITIALIZING, STEPPING = "instantiated", "initializing", "stepping"


class Instance:
    """``cls`` (a :class:`.interface.Component`) with parameters ``params``: a Params instance,
    or ``{fmi_name: value}`` over the class's defaults (checked when the component is built)."""

    def __init__(self, cls: type, params: Any = None):
        self.cls = cls
        self.defaults = cls.default_params()
        self.meta = param_meta(self.defaults)
        given = params if dataclasses.is_dataclass(params) else None
        self.values: dict[str, Any] = param_values(given if given is not None else self.defaults)
        self.u: list = [v.start for v in cls.INPUTS]
        self.phase = INSTANTIATED
        self.component = cls(given) if given is not None else self._build(self.values)
        self.built = dict(self.values)
        self.stale_params = False   # parameters changed since the component was built
        self.stale_outputs = True   # inputs changed since the outputs were computed
        self.retune = False         # a tunable parameter changed while stepping
        if params is not None and given is None:
            for name, value in dict(params).items():
                self.set_parameter(name, value)

    def _build(self, values: dict[str, Any]):
        """The component for these parameter values; ParameterError if one is not allowed."""
        return self.cls(with_values(self.defaults, values))

    # --- parameters and inputs ---------------------------------------------------------------
    def set_parameter(self, name: str, value: Any) -> bool:
        """Store a parameter value (``KeyError`` for an unknown name); False, and nothing
        changed, for a fixed parameter while stepping."""
        meta = self.meta[name]
        if self.phase == STEPPING and not meta.get("tunable"):
            return False
        self.values[name] = value
        if self.phase == STEPPING:
            self.retune = True
        else:
            self.stale_params = True
        return True

    def set_input(self, index: int, value: Any) -> None:
        self.u[index] = value
        self.stale_outputs = True

    def set_inputs(self, indices, values) -> None:
        u = self.u
        for i, v in zip(indices, values):
            u[i] = v
        self.stale_outputs = True

    def outputs(self) -> list:
        """The component's output list (not a copy), current for the inputs set so far."""
        if self.phase != STEPPING and (self.stale_params or self.stale_outputs):
            self._refresh(strict=False)
        return self.component.y

    def _refresh(self, strict: bool) -> None:
        """Initial state and outputs from the present parameters and inputs."""
        if self.stale_params:
            try:
                c = self._build(self.values)
            except ParameterError:
                if strict:
                    raise
                return  # reported at exit_initialization
            self.component, self.built, self.stale_params = c, dict(self.values), False
        c = self.component
        c.u[:] = self.u
        c.reset()
        c.update_outputs()
        self.stale_outputs = False

    # --- life cycle ----------------------------------------------------------------------------
    def enter_initialization(self) -> None:
        self.phase = INITIALIZING

    def exit_initialization(self) -> None:
        self._refresh(strict=True)
        self.phase = STEPPING

    def do_step(self, t: float, dt: float) -> None:
        """Advance from t to t + dt (s). Raises ``LifecycleError`` (before initialization),
        ``StepError`` (the step size), ``ParameterError`` (a retuned value; the previous values
        are kept) or ``InputError`` (a non-finite or out-of-range input); the component is not
        advanced then."""
        if self.phase != STEPPING:
            raise LifecycleError("fmi2DoStep before fmi2ExitInitializationMode")
        if not (math.isfinite(dt) and dt > 0.0):
            raise StepError("communication step size", dt, "a finite number > 0")
        if self.retune:
            self._apply_tuned()
        c = self.component
        held = list(c.u)
        c.u[:] = self.u
        try:
            c.check_inputs()
            c.step(t, dt)
        except QuadfdiError:
            c.u[:] = held
            raise

    def _apply_tuned(self) -> None:
        """Rebuild the component with changed tunable parameters, keeping its state."""
        try:
            c = self._build(self.values)
        except ParameterError as exc:
            self.values = dict(self.built)
            self.retune = False
            raise type(exc)(exc.name, exc.value, f"{exc.allowed}; the previous values are kept",
                            exc.component) from None
        c.u[:] = self.component.u
        c.set_state(self.component.get_state())
        self.component, self.built, self.retune = c, dict(self.values), False

    # --- state ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to go on from here, as plain JSON values (a deep copy)."""
        state = {
            "format": STATE_FORMAT, "component": self.cls.NAME, "phase": self.phase,
            "parameters": self.values, "built_parameters": self.built, "inputs": self.u,
            "stale_params": self.stale_params, "stale_outputs": self.stale_outputs,
            "retune": self.retune, "state": self.component.get_state(),
        }
        # through JSON: the saved state is exactly what serialization restores
        return json.loads(json.dumps(state))

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` dict (of any instance of the same component)."""
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT \
                or state.get("component") != self.cls.NAME:
            what = state.get("error") if isinstance(state, dict) and "error" in state else \
                f"not a {self.cls.NAME} FMU state of format {STATE_FORMAT}"
            raise StateError(f"cannot restore the FMU state: {what}")
        built = dict(state["built_parameters"])
        if built != self.built:
            self.component = self._build(built)
            self.built = built
        self.values = dict(state["parameters"])
        self.u[:] = state["inputs"]
        self.phase = state["phase"]
        self.stale_params = bool(state["stale_params"])
        self.stale_outputs = bool(state["stale_outputs"])
        self.retune = bool(state["retune"])
        self.component.set_state(state["state"])
