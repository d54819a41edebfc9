"""Scenario files: libcosim's format (JSON, or YAML for .yaml/.yml) plus a few keys of ours.

Example::

    {"description": "Rotor 2 lost at 3 s on the square course",
     "end": 20.0, "stepSize": 0.001,
     "defaults": {"model": "plant", "action": "override"},
     "events": [{"time": 3.0, "variable": "alpha[2]", "value": 1.0}],
     "parameters": {"wind.gust_force[1]": 3.0},
     "seed": 7,
     "system": "../"}

Keys (all optional except as noted):

``description``  free text.
``end``          stop time of the run, s, > 0 (default: the SSD's stopTime). libcosim resets every
                 modifier at ``end``, so a lasting fault needs ``end`` at or after the stop time.
``stepSize``     communication step, s, > 0, dividing ``end`` to 1e-9 relative (default: the SSD's
                 osp:FixedStepAlgorithm baseStepSize).
``defaults``     ``model``, ``variable``, ``action`` used by events that omit them.
``events``       list of ``{time, model, variable, action, value}``: at ``time`` (s, on the step
                 grid, within [0, end]) the input ``model.variable`` gets ``action``:
                 ``override`` (replace the value by ``value`` until reset), ``bias`` (add
                 ``value`` to the connected or own value until reset; Real and Integer inputs
                 only) or ``reset`` (remove the modifier; ``value`` not needed). A later event
                 on the same variable replaces the earlier modifier, as in libcosim. Event times
                 count from t = 0. Values: a number (Real, Integer), true/false (Boolean), a
                 string (String), an item name or value (Enumeration); an override must lie in
                 the input's declared range.
``parameters``   ``{"component.name": value}`` set before initialization (``name`` as in the
                 component's Params or the FMU's model description, vectors as ``name[i]`` or
                 a list for the whole vector). They apply after the SSD's parameter bindings
                 (``.ssv`` files), so the scenario wins; the bound values are checked too
                 (name, type, unit, range) and a bad one names its .ssv file.
``profiles``     ``{"component": "name"}``: the component's named parameter set, the file
                 ``<component>_<name>.ssv`` next to the SSD (``{"sensors": "outdoor"}`` takes
                 ``sensors_outdoor.ssv``), applied after the SSD's bindings and before
                 ``parameters``; checked like a bound set (a bad value names its file). A
                 string names one profile for every component that has it
                 (``"profiles": "outdoor"``: sensors, controller and detector outdoors).
``seed``         integer >= 0 given to every project component with a ``seed`` parameter unless
                 ``parameters`` sets it.
``system``       path of the system (a folder holding SystemStructure.ssd, an .ssd or an .ssp),
                 relative to the scenario file. Without it the project's own ``ssp/`` folder is
                 used (:data:`DEFAULT_SYSTEM`, shipped with the package).
``record``       list of ``"component.output"`` names to record in results.csv, summarize and
                 plot (default: every output); ``quadfdi run --record`` overrides it.

What each SSD component is (:func:`element_tables`): an FMU lying at its ``source`` next to the
SSD is read through its ``modelDescription.xml``; if the project built it (``quadfdi build``
marks its FMUs) it is that project component, else a foreign FMU, checked against its model
description alone. A source with no file behind it must name a project component
(``resources/<name>.fmu``), built on demand. SSD connectors, parameter sets, ``parameters``,
events and ``record`` are checked against each component's :class:`.system.variables.VariableTable`;
a project component's parameters also pass its Params' checks (ranges, cross-field rules).

Every problem is an :class:`InputFileError` naming the file, the field (``events[2].variable``),
the value and what is allowed; that holds for any content (:func:`.readfile.read_mapping`
refuses a file too large, one that is not UTF-8, and nesting too deep).
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

from ..components.params import is_number, names_text
from .errors import InputFileError
from .paths import SYSTEM_DIR
from .readfile import read_mapping
from .scenario_parameters import component_parameters, foreign_parameters
from .system.connectors import check_connectors
from .system.ssd import SystemStructure, load_ssd, relative_source
from .system.stepsizes import multirate_factors
from .system.variables import NUMERIC_TYPES, VariableTable, check_value, project_component

__all__ = ["DEFAULT_SYSTEM", "ACTIONS", "Event", "Scenario", "load_scenario", "element_tables",
           "check_record", "check_system", "connector_problems"]

#: the project's own system (``ssp/``)
DEFAULT_SYSTEM = SYSTEM_DIR
#: the modifier actions of libcosim's scenario format
ACTIONS = ("override", "bias", "reset")

_TOP_KEYS = ("description", "end", "stepSize", "defaults", "events", "parameters", "profiles",
             "seed", "system", "record")
_DEFAULT_KEYS = ("model", "variable", "action")
_EVENT_KEYS = ("time", "model", "variable", "action", "value")
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class Event:
    """One scenario event, checked: applied before the step that starts at ``step * step_size``."""

    index: int  # position in the file's event list, 0-based
    time: float  # s
    step: int
    model: str
    variable: str
    action: str  # override | bias | reset
    value: float | int | bool | str | None  # an Enumeration's integer value


@dataclass(frozen=True)
class Scenario:
    """A checked scenario bound to its system.

    ``params`` holds each component's Params: the defaults, then the SSD's parameter bindings,
    then the scenario's parameters and seed. ``bound`` holds the checked values of the bindings
    and ``parameters`` the scenario's, each as ``{model: {fmi_name: value}}``: an FMU slave is
    given ``bound`` as start values, then ``parameters``. ``classes`` the component class of
    each element.
    """

    file: Path
    description: str
    end: float  # s
    step_size: float  # s
    n_steps: int
    events: tuple[Event, ...]
    parameters: dict
    params: dict
    seed: int | None
    system_path: Path
    system: SystemStructure
    classes: dict = field(default_factory=dict)
    bound: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    fmus: dict = field(default_factory=dict)
    record: tuple | None = None
    # element -> how many base steps its own step spans (> 1 only: the SSD's osp:StepSizeHint)
    step_factors: dict = field(default_factory=dict)


def load_scenario(path: str | Path,
                  registry: Mapping[str, type] | Callable[[str], type] | None = None,
                  ) -> Scenario:
    """Read and check a scenario file and the system it runs on.

    ``registry`` maps a project component's name (the source stem ``resources/plant.fmu`` ->
    ``plant``, or the component a project FMU was built from) to its class; default
    :func:`quadfdi.components.component_class`. Checks every key, connector, event and parameter
    against the system's components; see the module docstring.
    """
    file = Path(path)
    data = read_mapping(file)
    for key in data:
        if key not in _TOP_KEYS:
            raise InputFileError(file, str(key), data[key], "one of the keys " + ", ".join(_TOP_KEYS))

    system_path = _system_path(file, data)
    system = load_ssd(system_path)
    classes, tables, fmus = element_tables(system, registry)

    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputFileError(file, "description", description, "a string")
    ex = system.experiment
    if ex.start != 0.0:
        raise InputFileError(system.file, "DefaultExperiment.startTime", ex.start,
                             "0 (scenario times count from 0)")
    end = _positive(file, data, "end", ex.stop, "stopTime")
    step = _positive(file, data, "stepSize", ex.step_size, "osp:FixedStepAlgorithm baseStepSize")
    n_steps = round(end / step)
    if n_steps < 1 or abs(n_steps * step - end) > _GRID_TOL * end:
        raise InputFileError(file, "stepSize", step,
                             f"a step that divides end = {end:g} s (end / stepSize = "
                             f"{end / step:.10g} is not an integer)")

    step_factors = multirate_factors(system, step)
    events = _events(file, data, tables, end, step)
    seed = data.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise InputFileError(file, "seed", seed, "an integer >= 0")
    parameters, params, bound = component_parameters(file, data, system, classes, seed)
    foreign_parameters(file, data, system, tables, classes, parameters, bound)
    record = data.get("record")
    if record is not None:
        record = check_record(file, "record", record, tables)
    return Scenario(file=file, description=description, end=float(end), step_size=float(step),
                    n_steps=n_steps, events=tuple(events), parameters=parameters, params=params,
                    seed=seed, system_path=system_path, system=system, classes=classes,
                    bound=bound, tables=tables, fmus=fmus, record=record,
                    step_factors=step_factors)


def _system_path(file: Path, data: dict) -> Path:
    value = data.get("system")
    if value is None:
        return DEFAULT_SYSTEM
    if not isinstance(value, str) or not value:
        raise InputFileError(file, "system", value, "a path to a system folder, .ssd or .ssp")
    p = (file.parent / value).resolve()
    ok = (p.is_dir() and (p / "SystemStructure.ssd").is_file()) or \
        (p.is_file() and p.suffix.lower() in (".ssd", ".ssp"))
    if not ok:
        raise InputFileError(file, "system", value,
                             f"a folder holding SystemStructure.ssd, an .ssd or an .ssp file, "
                             f"relative to the scenario file (looked at {p})")
    return p


def element_tables(system: SystemStructure, registry=None,
                   ) -> tuple[dict[str, type], dict[str, VariableTable], dict[str, Path]]:
    """``(classes, tables, fmus)`` of the system's components (see the module docstring):
    the class of each project component, every component's variable table, the FMU file of each
    foreign one. The SSD's connectors are checked against the tables by :func:`check_system`."""
    if registry is None:
        from ..components import REGISTRY as registry
    lookup = registry.__getitem__ if isinstance(registry, Mapping) else registry
    root = Path(system.root or Path(system.file).parent)
    classes: dict[str, type] = {}
    tables: dict[str, VariableTable] = {}
    fmus: dict[str, Path] = {}
    for el in system.elements:
        where = f"Component[{el.name}].source"
        rel = relative_source(el.source)
        here = root / rel if rel is not None else None
        name = el.stem
        if here is not None and here.is_file():
            # a file that is no zip archive cannot be a foreign FMU: a placeholder for the
            # project component its stem names (as in an archive packed without FMUs)
            name = project_component(here) or (None if zipfile.is_zipfile(here) else el.stem)
            cls = _lookup(system, where, el.source, lookup, name) if name else None
            if cls is None:
                tables[el.name] = VariableTable.of_fmu(here, f"{system.file}: {where} = "
                                                       f"{el.source!r}")
                fmus[el.name] = here
                continue
        else:
            cls = _lookup(system, where, el.source, lookup, name)
            if cls is None:
                known = ", ".join(registry) if isinstance(registry, Mapping) else ""
                raise InputFileError(
                    system.file, where, el.source,
                    "an FMU file next to the SSD (looked at "
                    f"{here if here is not None else el.source}), or a project component "
                    + (f"(resources/<name>.fmu with <name> one of {known})" if known
                       else "(resources/<name>.fmu)"))
        classes[el.name] = cls
        tables[el.name] = VariableTable.of_component(cls, component=name)
    return classes, tables, fmus


def connector_problems(scenario: Scenario) -> list[InputFileError]:
    """Every SSD connector that disagrees with the variable behind it (name, kind, type, unit;
    :func:`.system.connectors.check_connectors`), as errors naming the SSD, the connector, what the
    SSD says and what the component has. ``quadfdi check`` lists them; a run refuses the first
    (:func:`check_system`)."""
    out = []
    system, tables = scenario.system, scenario.tables or \
        {n: VariableTable.of_component(c) for n, c in scenario.classes.items()}
    for m in check_connectors(system, tables, complete=False):
        label = tables[m.element].label
        if m.aspect.startswith("missing"):
            names = tables[m.element].of_causality(m.in_ssd)
            allowed = (f"{m.aspect}: an {m.in_ssd} of {label}: "
                       + (names_text(names) or "it has none"))
        else:
            allowed = f"{m.aspect}: {label} has {m.in_class!r}"
        out.append(InputFileError(system.file, f"Component[{m.element}].Connector[{m.connector}]",
                                  m.in_ssd, allowed))
    return out


def check_system(scenario: Scenario) -> None:
    """Raise the first of :func:`connector_problems`."""
    for problem in connector_problems(scenario):
        raise problem


def _lookup(system: SystemStructure, where: str, source: str, lookup, name: str) -> type | None:
    try:
        return lookup(name)
    except KeyError:
        return None
    except ImportError as e:
        raise InputFileError(system.file, where, source,
                             f"a component that can be imported ({e})") from None


def _positive(file: Path, data: dict, key: str, default: float | None, ssd_name: str) -> float:
    value = data.get(key, default)
    if value is None:
        raise InputFileError(file, key, None, f"a number > 0, s (the system gives no {ssd_name})")
    if not is_number(value) or not math.isfinite(value) or value <= 0:
        raise InputFileError(file, key, value, "a finite number > 0, s")
    return float(value)


def _events(file: Path, data: dict, tables: dict[str, VariableTable], end: float,
            step: float) -> list[Event]:
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise InputFileError(file, "defaults", defaults, "a mapping with model, variable, action")
    for key, value in defaults.items():
        if key not in _DEFAULT_KEYS:
            raise InputFileError(file, f"defaults.{key}", value,
                                 "one of the keys " + ", ".join(_DEFAULT_KEYS))
    raw = data.get("events", [])
    if not isinstance(raw, list):
        raise InputFileError(file, "events", raw, "a list of events")
    out: list[Event] = []
    for n, ev in enumerate(raw):
        where = f"events[{n}]"
        if not isinstance(ev, dict):
            raise InputFileError(file, where, ev, "a mapping with time, model, variable, action, "
                                 "value")
        for key, value in ev.items():
            if key not in _EVENT_KEYS:
                raise InputFileError(file, f"{where}.{key}", value,
                                     "one of the keys " + ", ".join(_EVENT_KEYS))
        t = ev.get("time")
        if not is_number(t) or not math.isfinite(t) or not 0.0 <= t <= end:
            raise InputFileError(file, f"{where}.time", t, f"a time within [0, end = {end:g}] s")
        k = round(t / step)
        if abs(k * step - t) > _GRID_TOL * max(abs(t), step):
            raise InputFileError(file, f"{where}.time", t,
                                 f"a time on the step grid (a multiple of stepSize = {step:g} s)")
        model = _given(file, ev, defaults, "model", where)
        if model not in tables:
            raise InputFileError(file, f"{where}.model", model,
                                 "one of the components: " + ", ".join(tables))
        variable = _given(file, ev, defaults, "variable", where)
        inputs = tables[model].inputs
        if variable not in inputs:
            raise InputFileError(file, f"{where}.variable", variable,
                                 f"an input of {model}: " + (names_text(inputs) or "it has none"))
        var = inputs[variable]
        action = _given(file, ev, defaults, "action", where)
        if action not in ACTIONS:
            raise InputFileError(file, f"{where}.action", action, " | ".join(ACTIONS))
        if action == "bias" and var.type not in NUMERIC_TYPES:
            raise InputFileError(file, f"{where}.action", action,
                                 f"override | reset ({model}.{variable} is {_article(var.type)}; "
                                 "a bias adds to Real and Integer inputs only)")
        value = ev.get("value")
        if action == "reset":
            if value is not None and not is_number(value):
                raise InputFileError(file, f"{where}.value", value, "a number or nothing (reset)")
            value = None
        elif action == "bias":
            value, allowed = check_value(replace(var, min=None, max=None, lo_open=False), value,
                                         f"{model}.{variable}")
            if allowed is not None:
                raise InputFileError(file, f"{where}.value", ev.get("value"),
                                     f"{allowed}, the bias of {model}.{variable}")
        else:
            value, allowed = check_value(var, value, f"{model}.{variable}")
            if allowed is not None:
                raise InputFileError(file, f"{where}.value", ev.get("value"), allowed)
        out.append(Event(n, float(t), k, model, variable, action, value))
    return out


def _article(kind: str) -> str:
    return f"an {kind}" if kind[0] in "AEIOU" else f"a {kind}"


def check_record(file: Any, field_name: str, names: Any,
                 tables: dict[str, VariableTable]) -> tuple[str, ...]:
    """``names`` (a list of ``"component.output"``) checked against the components' outputs;
    InputFileError naming ``file`` and ``field_name`` otherwise."""
    if not isinstance(names, list) or not names:
        raise InputFileError(file, field_name, names,
                             'a non-empty list of outputs, e.g. ["plant.pos[3]"]')
    seen = set()
    for n, name in enumerate(names):
        where = f"{field_name}[{n}]"
        model, dot, var = name.partition(".") if isinstance(name, str) else ("", "", "")
        if not dot or model not in tables:
            raise InputFileError(file, where, name, '"component.output" with a component of '
                                 + ", ".join(tables))
        outputs = tables[model].outputs
        if var not in outputs:
            raise InputFileError(file, where, name, f"an output of {model}: "
                                 + (names_text(outputs) or "it has none"))
        if name in seen:
            raise InputFileError(file, where, name, "each output once")
        seen.add(name)
    return tuple(names)


def _given(file: Path, ev: dict, defaults: dict, key: str, where: str) -> str:
    value = ev.get(key, defaults.get(key))
    if not isinstance(value, str):
        raise InputFileError(file, f"{where}.{key}", value,
                             "a string, given in the event or in defaults")
    return value
