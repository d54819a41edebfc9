"""libcosim (libcosimpy) as the reference master for our SSP system and scenario files.

:func:`run_libcosim` loads the system with ``CosimExecution.from_ssp_file`` (a folder holding
``SystemStructure.ssd`` and ``resources/<name>.fmu``, or an ``.ssp``), hands the scenario to
libcosim's own scenario manager, records every output at every step with a time-series observer
and returns ``(times, {"component.variable": values})``, the same names and rows as our master's
``results.csv`` (row 0 is the state after initialization, row k the outputs at t_k = k dt).
:func:`assemble_system` builds such a folder from ``ssp/SystemStructure.ssd``, the ``.ssv`` files
next to it and a folder of built FMUs.

What libcosim does (libcosim 0.11, the version inside libcosimpy 0.0.6), and how it lines up
with :class:`.master.Master`:

* Initialization (``fixed_step_algorithm::initialize``): parameters/initial values are set, then
  fmi2SetupExperiment + fmi2EnterInitializationMode; N = number of slaves passes of "set the
  inputs set so far, read the outputs, transfer outputs to inputs"; then
  fmi2ExitInitializationMode, outputs read and transferred once more, so step 0 gets the outputs
  read after exit. Our master propagates until the outputs stop changing (at most 10 passes) and
  steps from the inputs it set before exit. The two agree when the system settles in fewer than
  N passes and exit does not change the outputs (our FMUs recompute the same outputs at exit).
* Events: the scenario manager runs before each step (``step_commencing``) and executes every
  event with ``time <= t_k`` (times in integer nanoseconds, counted from loading: we load at
  t = 0), so an event at t_k modifies the inputs of the step that starts at t_k, as in our master.
  Events are kept in an unordered map: two events on one variable at one step run in no defined
  order. At ``end`` (or, without ``end``, right after the last event) every modifier is reset.
* libcosim reads no ``stepSize``/``parameters``/``seed``/``description``/``system`` (its parser
  looks keys up and ignores the rest; it does not reject them). We still hand it a normalized
  copy (:func:`libcosim_scenario`): ``end`` always written (our default is the SSD's stopTime,
  libcosim's default is "reset right after the last event"), event times put exactly on the step
  grid (libcosim truncates seconds to nanoseconds; our loader accepts times 1e-9 relative off the
  grid), defaults filled in, Integer values written as integers (libcosim reads them with
  ``as<int>``), and of several events on one variable at one step only the last (the one our
  master leaves standing). ``parameters`` (and ``seed``) are set as initial values through
  ``real_initial_value``/``integer_initial_value`` before the first step.
* An unknown model or variable in a scenario is undefined behaviour in libcosim, so the scenario
  is checked by our loader and against the variables libcosim itself loaded before it is handed on.
* A failing step makes ``simulate_until`` return False; :class:`.errors.SlaveError` carries the
  slave (parsed from libcosim's message), the time of the failed step and the message.
* Types: Real and Integer outputs are recorded with libcosim's time-series observer, Boolean and
  String outputs with its last-value observer after every step (from row 1 on: that observer
  cannot be read before the first step, so their row 0 is None). libcosim 0.11 does not support
  Enumeration variables: it ignores them in a model description, and its SSP parser aborts the
  process on an ``ssc:Enumeration`` connector or an ``ssv:Enumeration`` value, so a system or
  scenario that uses one is refused here with :class:`.errors.NotAvailableError` first. A
  foreign FMU (any FMU next to the SSD) is loaded as it is.

libcosimpy is a test dependency (``pip install .[test]``); without it the functions here raise
:class:`.errors.NotAvailableError`.
"""
from __future__ import annotations

import ctypes
import json
import math
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Sequence

from .errors import InputFileError, NotAvailableError, QuadfdiError, SlaveError
from .scenario import DEFAULT_SYSTEM, Scenario, load_scenario
from .slaves.locate import locate_fmu
from .system.ssd import load_ssd

__all__ = ["NS", "assemble_system", "libcosim_scenario", "run_libcosim", "LibcosimRun",
           "refuse_enumerations"]

#: nanoseconds per second: libcosim's time unit
NS = 1_000_000_000
_SSD = "SystemStructure.ssd"
_CHUNK = 1000  # steps per simulate_until call; the time-series buffer holds one chunk


def _libcosim():
    try:
        from libcosimpy import CosimLogging, _internal
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as e:  # pragma: no cover - libcosimpy is an optional test dependency
        raise NotAvailableError(f"libcosimpy is not installed ({e}); pip install libcosimpy")
    return CosimExecution, CosimLogging, CosimManipulator, CosimObserver, CosimVariableType, \
        _internal


def assemble_system(fmu_dir: str | Path | None = None, dest: str | Path | None = None,
                    ssd: str | Path | None = None) -> Path:
    """A folder libcosim can load: ``SystemStructure.ssd``, every ``.ssv`` next to it (and every
    parameter-binding source the SSD names) and ``resources/<stem>.fmu`` for each component.

    ``ssd``: the SSD file or its folder (default the project's ``ssp/``); ``fmu_dir``: where the
    built FMUs are (default ``build/fmus``, built if missing, as for ``engine="cosim"``); an FMU
    lying next to the SSD (``resources/plant.fmu``) is used first. ``dest``: the folder to fill
    (default a new temporary folder; the caller removes it).
    """
    src = Path(ssd) if ssd is not None else DEFAULT_SYSTEM
    ssd_file = src / _SSD if src.is_dir() else src
    system = load_ssd(ssd_file)
    folder = Path(dest) if dest is not None else Path(tempfile.mkdtemp(prefix="quadfdi-lc-"))
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ssd_file, folder / _SSD)
    for ssv in ssd_file.parent.glob("*.ssv"):
        shutil.copyfile(ssv, folder / ssv.name)
    for el in system.elements:
        for b in getattr(el, "bindings", ()) or ():
            source = getattr(b, "source", "")
            if source and (ssd_file.parent / source).is_file():
                target = folder / source
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(ssd_file.parent / source, target)
        fmu = locate_fmu(system, el, Path(fmu_dir) if fmu_dir is not None else None)
        target = folder / el.source
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmu, target)
    return folder


def libcosim_scenario(scenario: Scenario) -> dict:
    """The scenario as libcosim should see it (see the module docstring): ``end``, and each
    event with ``time`` on the step grid, ``model``, ``variable``, ``action`` and ``value``."""
    keep: dict[tuple, Any] = {}
    for ev in sorted(scenario.events, key=lambda e: (e.step, e.index)):
        keep[(ev.step, ev.model, ev.variable)] = ev  # a later event on the same input wins
    events = []
    for ev in sorted(keep.values(), key=lambda e: (e.step, e.index)):
        item = {"time": _grid_time(ev.step, scenario.step_size), "model": ev.model,
                "variable": ev.variable, "action": ev.action}
        if ev.action != "reset":
            item["value"] = ev.value  # int for Integer inputs (the loader converted it)
        events.append(item)
    return {"end": scenario.end, "events": events}


def refuse_enumerations(scenario: Scenario) -> None:
    """NotAvailableError when the system or scenario uses an Enumeration variable (a connector,
    a parameter-set value, a scenario parameter or event): libcosim 0.11 does not support them
    and its SSP parser aborts the whole process on some (see the module docstring)."""
    def refuse(what: str) -> None:
        raise NotAvailableError(f"libcosim 0.11 (libcosimpy) does not support Enumeration "
                                f"variables, and {what} is one: run this system with our master "
                                "(quadfdi run)")

    for el in scenario.system.elements:
        for c in el.connectors:
            if c.type == "Enumeration":
                refuse(f"the connector {el.name}.{c.name}")
        for b in el.bindings:
            for p in b.parameter_set.parameters:
                if p.type == "Enumeration":
                    refuse(f"the parameter {el.name}.{p.name} of {b.parameter_set.file}")
    tables = getattr(scenario, "tables", None) or {}
    for model, values in scenario.parameters.items():
        for name in values:
            var = tables[model].get(name) if model in tables else None
            if var is not None and var.type == "Enumeration":
                refuse(f"the scenario parameter {model}.{name}")
    for ev in scenario.events:
        var = tables[ev.model].get(ev.variable) if ev.model in tables else None
        if var is not None and var.type == "Enumeration":
            refuse(f"the event input {ev.model}.{ev.variable}")


def _grid_time(step: int, step_size: float) -> float:
    """k dt in seconds such that libcosim's truncation to nanoseconds gives exactly k dt_ns."""
    ns = step * _step_ns(step_size)
    t = ns / NS
    while int(t * NS) < ns:  # libcosim: duration_cast<nanoseconds>(duration<double>(t))
        t = math.nextafter(t, math.inf)
    return t


def _step_ns(step_size: float) -> int:
    ns = round(step_size * NS)
    if ns < 1 or abs(ns - step_size * NS) > 1e-6 * max(1.0, ns):
        raise QuadfdiError(f"stepSize = {step_size!r} s is not a whole number of nanoseconds "
                           "(libcosim's time unit)")
    return ns


class LibcosimRun:
    """One libcosim execution of a scenario: load, set parameters, load the scenario, observe,
    step (:meth:`run`), free (:meth:`close`). :func:`run_libcosim` is the one-call form."""

    def __init__(self, system: str | Path, scenario: Scenario,
                 variables: Sequence[str] | None = None, *,
                 scenario_file: str | Path | None = None, log_level: str = "WARNING"):
        (CosimExecution, CosimLogging, CosimManipulator, CosimObserver, CosimVariableType,
         self._internal) = _libcosim()
        refuse_enumerations(scenario)
        CosimLogging.log_output_level(getattr(CosimLogging.CosimLogLevel, log_level))
        self.scenario = scenario
        self.step_ns = _step_ns(scenario.step_size)
        self.n_steps = scenario.n_steps
        path = Path(system)
        if not (path.is_file() or (path / _SSD).is_file()):
            raise InputFileError(path, "(system)", str(path),
                                 f"a folder holding {_SSD} and resources/, or an .ssp file")
        self.execution = None
        try:
            self.execution = CosimExecution.from_ssp_file(str(path), step_size=self.step_ns)
        except AssertionError:
            raise QuadfdiError(f"libcosim could not load {path}: "
                               f"{self._internal.get_last_error_message()}") from None
        ex = self.execution
        self.slaves = {info.name.decode(): info.index for info in ex.slave_infos()}
        self.vars: dict[str, dict[str, tuple]] = {}  # slave -> name -> (vr, type, causality)
        self.outputs: list[str] = []  # every output, slave by slave in SSD order, FMU order
        order = [e.name for e in scenario.system.elements if e.name in self.slaves]
        order += [n for n in sorted(self.slaves, key=self.slaves.get) if n not in order]
        for name in order:
            table = {}
            for v in ex.slave_variables(self.slaves[name]):
                table[v.name.decode()] = (v.reference, v.type, v.causality)
            self.vars[name] = table
            self.outputs += [f"{name}.{n}" for n, (_, _, c) in table.items() if c == 2]
        self._check_against_execution()
        # slave index -> base steps per step of that slave (libcosim read the same SSD hints)
        self._factors = {self.slaves[name]: n
                         for name, n in (getattr(scenario, "step_factors", None) or {}).items()}
        self._set_parameters()
        # our own normalized copy of the scenario for libcosim's parser
        self._tmp = Path(tempfile.mkdtemp(prefix="quadfdi-lc-scenario-"))
        lc_file = self._tmp / "scenario.json"
        lc_file.write_text(json.dumps(libcosim_scenario(scenario), indent=1))
        self.scenario_file = Path(scenario_file) if scenario_file is not None else lc_file
        self.manager = CosimManipulator.create_scenario_manager()
        if not ex.add_manipulator(self.manager):
            raise QuadfdiError(f"libcosim: add_manipulator failed: {self._last_error()}")
        if not ex.load_scenario(self.manager, str(self.scenario_file)):
            raise InputFileError(self.scenario_file, "(libcosim scenario)",
                                 str(scenario.file), f"a scenario libcosim can load "
                                 f"({self._last_error()})")
        self.names = list(self.outputs if variables is None else variables)
        self._observed = []  # (name, slave index, vr, is_int): the time series
        self._last_observed = []  # (name, slave index, vr, type): Boolean and String outputs
        for qualified in self.names:
            slave, _, var = qualified.partition(".")
            entry = self.vars.get(slave, {}).get(var)
            if entry is None:
                raise KeyError(f"libcosim: no variable {qualified!r} in this system")
            vr, vtype, _ = entry
            if vtype in (0, 1):  # REAL, INTEGER: what the time-series observer records
                self._observed.append((qualified, self.slaves[slave], vr, vtype == 1))
            else:  # STRING (2), BOOLEAN (3)
                self._last_observed.append((qualified, self.slaves[slave], vr, vtype))
        self.observer = CosimObserver.create_time_series(buffer_size=_CHUNK + 1)
        if not ex.add_observer(self.observer):
            raise QuadfdiError(f"libcosim: add_observer failed: {self._last_error()}")
        for _, s, vr, is_int in self._observed:
            kind = CosimVariableType.INTEGER if is_int else CosimVariableType.REAL
            if not self.observer.start_time_series(s, vr, kind):
                raise QuadfdiError(f"libcosim: cannot observe {s}/{vr}: {self._last_error()}")
        self.last_values = None
        if self._last_observed:
            self.last_values = CosimObserver.create_last_value()
            if not ex.add_observer(self.last_values):
                raise QuadfdiError(f"libcosim: add_observer failed: {self._last_error()}")
        self._readers()

    # -- checks and set-up -------------------------------------------------------------------
    def _check_against_execution(self) -> None:
        """Every element, event input and parameter of the scenario must exist in what libcosim
        loaded (an unknown one is undefined behaviour in its scenario parser)."""
        sc = self.scenario
        want = {e.name for e in sc.system.elements}
        if want != set(self.slaves):
            raise InputFileError(sc.file, "system", sorted(self.slaves),
                                 f"a system with the scenario's components {sorted(want)}")
        for ev in sc.events:
            entry = self.vars[ev.model].get(ev.variable)
            if entry is None or entry[2] not in (0, 1):  # INPUT or PARAMETER
                raise InputFileError(sc.file, f"events[{ev.index}].variable", ev.variable,
                                     f"an input of {ev.model} in the FMU libcosim loaded")
        for model, values in sc.parameters.items():
            for name in values:
                if name not in self.vars[model]:
                    raise InputFileError(sc.file, "parameters", f"{model}.{name}",
                                         f"a variable of {model} in the FMU libcosim loaded")

    def _set_parameters(self) -> None:
        ex = self.execution
        for model, values in self.scenario.parameters.items():
            s = self.slaves[model]
            for name, value in values.items():
                vr, vtype, _ = self.vars[model][name]
                if vtype == 0:
                    ok = ex.real_initial_value(s, vr, float(value))
                elif vtype == 1:
                    ok = ex.integer_initial_value(s, vr, int(value))
                elif vtype == 3:
                    ok = ex.boolean_initial_value(s, vr, bool(value))
                else:
                    ok = ex.string_initial_value(s, vr, str(value))
                if not ok:
                    raise QuadfdiError(f"libcosim: cannot set {model}.{name} = {value!r}: "
                                       f"{self._last_error()}")

    def _readers(self) -> None:
        # libcosimpy's sample readers drop a sample when step 0 is among them (they count
        # the zeros in the step numbers); call the C functions and use the count they return
        lib = self._internal.libcosimc()
        n = _CHUNK + 1
        self._values_r = (ctypes.c_double * n)()
        self._values_i = (ctypes.c_int * n)()
        self._steps = (ctypes.c_int64 * n)()
        self._times = (ctypes.c_int64 * n)()
        ptr = ctypes.c_void_p
        sig = [ptr, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t, ptr, ptr, ptr]
        self._get_r = lib.cosim_observer_slave_get_real_samples
        self._get_i = lib.cosim_observer_slave_get_integer_samples
        for f in (self._get_r, self._get_i):
            f.argtypes, f.restype = sig, ctypes.c_int64
        self._obs_ptr = ctypes.cast(self.observer.ptr(), ptr)

    def _last_error(self) -> str:
        return self._internal.get_last_error_message()

    # -- run ---------------------------------------------------------------------------------
    def run(self) -> tuple[list[float], dict[str, list]]:
        """Step to the scenario's end; ``(times, {name: values})`` with ``n_steps + 1`` rows."""
        ex = self.execution
        series: dict[str, list] = {name: [] for name in self.names}
        for name, *_ in self._last_observed:
            series[name].append(None)  # the last-value observer has nothing before step 1
        steps: list[int] = []
        next_step = 0  # first step number not read yet (0: the state after initialization)
        done = 0
        while done < self.n_steps:
            target = min(done + _CHUNK, self.n_steps)
            # with Boolean or String outputs observed: one step at a time, reading their values
            for stop in (range(done + 1, target + 1) if self._last_observed else (target,)):
                if not ex.simulate_until(stop * self.step_ns):
                    self._fail(round(ex.status().current_time / self.step_ns))
                self._read_last(series)
            done = round(ex.status().current_time / self.step_ns)
            if done != target:
                raise QuadfdiError(f"libcosim stopped at step {done}, not {target}")
            next_step = self._read(next_step, done, series, steps)
        times = [round(k * self.step_ns / NS, 9) for k in steps]
        return times, series

    def _read(self, first: int, last: int, series: dict, steps: list) -> int:
        # a slave stepping every n base steps (osp:StepSizeHint) has samples at the steps that
        # are multiples of n (and step 0): its value is held in between, as our master holds it
        count = last - first + 1
        factors = self._factors
        for name, s, vr, is_int in self._observed:
            values = self._values_i if is_int else self._values_r
            get = self._get_i if is_int else self._get_r
            n = factors.get(s, 1)
            lo = -(-first // n) * n  # the first sample step in [first, last]
            want = 0 if lo > last else (last - lo) // n + 1
            # libcosim reads the samples of the steps [lo, lo + span): span counts steps
            got = get(self._obs_ptr, s, vr, lo, last - lo + 1, ctypes.addressof(values),
                      ctypes.addressof(self._steps), ctypes.addressof(self._times)) \
                if want else 0
            if got != want or (want and (self._steps[0] != lo
                                         or self._steps[want - 1] != lo + (want - 1) * n)):
                raise QuadfdiError(f"libcosim: {name}: read {got} samples from step {lo}, "
                                   f"expected {want} ({self._last_error() if got < 0 else ''})")
            if n == 1:
                series[name].extend(values[:count])
                continue
            column = series[name]
            held = column[-1] if column else None
            j = 0
            for k in range(first, last + 1):
                if j < want and k == lo + j * n:
                    held = values[j]
                    j += 1
                column.append(held)
        steps.extend(range(first, last + 1))
        return last + 1

    def _read_last(self, series: dict) -> None:
        for name, s, vr, vtype in self._last_observed:
            if vtype == 3:
                value = bool(self.last_values.last_boolean_values(s, [vr])[0])
            else:
                raw = self.last_values.last_string_values(s, [vr])[0]
                value = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
            series[name].append(value)

    def _fail(self, done: int) -> None:
        """Raise SlaveError for a failed simulate_until: libcosim's message names the slave
        ("Simulation error: plant: Step not complete"); its clock stayed at the failed step's
        start. The FMU's own message goes to libcosim's log (stderr), not into the error."""
        message = self._last_error().strip() or "step failed"
        now = self.execution.status().current_time
        t = (now if now else done * self.step_ns) / NS
        hits = []
        for name in self.slaves:
            m = re.search(rf"(?:^|\s){re.escape(name)}: ", message)
            if m:
                hits.append((m.start(), name))
        slave = min(hits)[1] if hits else "?"
        raise SlaveError(slave, t, f"libcosim: {message}")

    def close(self) -> None:
        """Free the execution (and its FMU instances) and the temporary scenario copy."""
        for attr in ("execution", "observer", "last_values", "manager"):
            if getattr(self, attr, None) is not None:
                setattr(self, attr, None)
        if getattr(self, "_tmp", None) is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_libcosim(system_dir_or_ssp: str | Path | None, scenario_path: str | Path,
                 variables: Sequence[str] | None = None, *, fmu_dir: str | Path | None = None,
                 scenario_file: str | Path | None = None,
                 ) -> tuple[list[float], dict[str, list]]:
    """Run ``scenario_path`` with libcosim on the system ``system_dir_or_ssp``.

    ``system_dir_or_ssp``: a folder with ``SystemStructure.ssd`` and ``resources/*.fmu`` (or an
    ``.ssp``); None assembles one from the scenario's system and ``fmu_dir``
    (:func:`assemble_system`). The scenario is checked with :func:`.scenario.load_scenario`; its
    ``parameters``/``seed`` become libcosim initial values and libcosim's scenario manager gets
    :func:`libcosim_scenario` of it (``scenario_file`` overrides that file, e.g. to hand libcosim
    the original). ``variables``: ``component.variable`` names to record (any Real or Integer
    variable; default every output). Returns ``(times, {name: values})``: ``times`` in s
    (k dt, rounded to 1e-9 s), rows 0..N (row 0 after initialization). A failed step raises
    :class:`.errors.SlaveError` (slave, time of the failed step, libcosim's message).
    """
    scenario = load_scenario(scenario_path)
    tmp = None
    if system_dir_or_ssp is None:
        tmp = assemble_system(fmu_dir, ssd=scenario.system.ssd_path)
        system_dir_or_ssp = tmp
    try:
        run = LibcosimRun(system_dir_or_ssp, scenario, variables, scenario_file=scenario_file)
        try:
            return run.run()
        finally:
            run.close()
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
