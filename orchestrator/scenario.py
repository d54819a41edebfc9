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
the value and what is allowed; that holds for any content (:func:`read_mapping` refuses a file
over :data:`MAX_FILE_BYTES`, one that is not UTF-8, and nesting deeper than :data:`MAX_DEPTH`).
"""
from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

from ..components.params import (ParameterError, is_number, names_text, param_names,
                                 param_values, with_values)
from .errors import InputFileError
from .paths import SYSTEM_DIR
from .system.ssd import SystemStructure, check_connectors, load_ssd, relative_source
from .system.ssv import apply_parameter_sets, check_parameter_sets, load_ssv
from .system.stepsizes import multirate_factors
from .system.variables import NUMERIC_TYPES, VariableTable, check_value, project_component

__all__ = ["DEFAULT_SYSTEM", "ACTIONS", "MAX_FILE_BYTES", "MAX_DEPTH", "Event", "Scenario",
           "load_scenario", "read_mapping", "element_tables", "check_record", "check_system",
           "connector_problems"]

#: the project's own system (``ssp/``)
DEFAULT_SYSTEM = SYSTEM_DIR
#: largest scenario or sweep-spec file read, bytes
MAX_FILE_BYTES = 16 * 2**20
#: deepest nesting of lists and mappings in a scenario or sweep spec
MAX_DEPTH = 64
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


def _no_duplicates(file: Path):
    def hook(pairs):
        out = {}
        for k, v in pairs:
            if k in out:
                raise InputFileError(file, k, v, f"each key once (also given as {out[k]!r})")
            out[k] = v
        return out
    return hook


def read_mapping(path: str | Path, kind: str = "scenario file") -> dict:
    """The top-level mapping of a JSON (.json) or YAML (.yaml/.yml) file; InputFileError if the
    file is missing, unreadable, too large, not UTF-8, malformed, nested too deep or not a
    mapping. ``kind`` names the file in messages."""
    file = Path(path)
    suffix = file.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise InputFileError(file, "(file)", file.name, f"a .json, .yaml or .yml {kind}")
    try:
        size = file.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputFileError(file, "(file)", f"{size} bytes",
                                 f"a {kind} of at most {MAX_FILE_BYTES} bytes")
        text = file.read_bytes().decode("utf-8-sig")  # a byte-order mark is allowed
    except FileNotFoundError:
        raise InputFileError(file, "(file)", str(file), f"an existing {kind}") from None
    except IsADirectoryError:
        raise InputFileError(file, "(file)", str(file), f"a {kind}, not a folder") from None
    except UnicodeDecodeError as e:
        raise InputFileError(file, "(encoding)", f"byte {e.start}",
                             f"a UTF-8 text file ({e.reason})") from None
    except OSError as e:
        raise InputFileError(file, "(file)", str(file), f"a readable {kind} ({e})") from None
    try:
        if suffix == ".json":
            try:
                data = json.loads(text, object_pairs_hook=_no_duplicates(file))
            except json.JSONDecodeError as e:
                raise InputFileError(file, "(syntax)", f"line {e.lineno}, column {e.colno}",
                                     f"valid JSON ({e.msg})") from None
        else:
            import yaml

            try:
                data = yaml.safe_load(text)
            except yaml.YAMLError as e:
                mark = getattr(e, "problem_mark", None)
                where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"
                raise InputFileError(file, "(syntax)", where,
                                     f"valid YAML ({getattr(e, 'problem', None) or e})") from None
    except RecursionError:
        raise InputFileError(file, "(structure)", "nested too deep to read",
                             f"lists and mappings nested at most {MAX_DEPTH} levels") from None
    if _depth(data) > MAX_DEPTH:
        raise InputFileError(file, "(structure)", f"nested more than {MAX_DEPTH} levels",
                             f"lists and mappings nested at most {MAX_DEPTH} levels")
    if not isinstance(data, dict):
        raise InputFileError(file, "(top level)", type(data).__name__, "a mapping of keys")
    return data


def _depth(value, limit: int = MAX_DEPTH + 1) -> int:
    """How deep lists and mappings nest in ``value`` (a scalar 0, ``{}`` 1; counting stops past
    ``limit``)."""
    depth, level = 0, [value]
    while depth <= limit:
        containers = [v for v in level if isinstance(v, (dict, list))]
        if not containers:
            break
        depth += 1
        level = [x for c in containers for x in (c.values() if isinstance(c, dict) else c)]
    return depth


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
    parameters, params, bound = _parameters(file, data, system, classes, seed)
    _foreign_parameters(file, data, system, tables, classes, parameters, bound)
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
    :func:`.system.ssd.check_connectors`), as errors naming the SSD, the connector, what the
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


def _parameters(file: Path, data: dict, system: SystemStructure, classes: dict[str, type],
                seed: int | None) -> tuple[dict, dict, dict]:
    raw = data.get("parameters", {})
    if not isinstance(raw, dict):
        raise InputFileError(file, "parameters", raw, 'a mapping {"component.name": value}')
    values: dict[str, dict[str, Any]] = {e.name: {} for e in system.elements}
    keys: dict[tuple[str, str], str] = {}
    for key, value in raw.items():
        where = f"parameters[{key!r}]"
        model, dot, name = str(key).partition(".")
        if not dot or not name:
            raise InputFileError(file, where, key, '"component.name", e.g. "plant.m_body"')
        if model not in values:
            raise InputFileError(file, where, key,
                                 "a parameter of one of the components: " + ", ".join(values))
        if isinstance(value, list):  # a whole vector
            items = [(f"{name}[{i}]", v) for i, v in enumerate(value, start=1)]
        else:
            items = [(name, value)]
        for fmi_name, v in items:
            values[model][fmi_name] = v
            keys[(model, fmi_name)] = key
    profiles = _profiles(file, data, system, classes)
    params: dict[str, Any] = {}
    bound: dict[str, dict[str, Any]] = {}
    for model, cls in classes.items():
        element = system.element(model)
        defaults, origin = apply_parameter_sets(element.parameter_sets, cls.default_params(),
                                                model)
        coerced = param_values(defaults)
        bound[model] = {n: coerced[n] for n in origin}
        if model in profiles:  # checked like a bound set; the scenario's own values win
            with_profile, chosen = apply_parameter_sets((profiles[model],), defaults, model)
            coerced = param_values(with_profile)
            values[model] = {**{n: coerced[n] for n in chosen}, **values[model]}
        given = values[model]
        explicit = {n for (m, n) in keys if m == model}
        if seed is not None and "seed" in param_names(defaults) and "seed" not in explicit:
            given["seed"] = seed
        try:
            p = with_values(defaults, given)
        except KeyError as e:
            bad = e.args[0]
            raise InputFileError(file, f"parameters[{keys.get((model, bad), model + '.' + bad)!r}]",
                                 f"{model}.{bad}", f"a parameter of {model}: "
                                 + names_text(param_names(defaults))) from None
        except ParameterError as e:
            key = keys.get((model, e.name), f"{model}.{e.name}")
            raise InputFileError(file, f"parameters[{key!r}]", e.value, e.allowed) from None
        try:
            cls(p)  # the constructor checks the ranges and the class's cross-field rules
        except ParameterError as e:
            key = keys.get((model, e.name))
            if key is None and e.name in origin and e.name not in given:
                pset, par = origin[e.name]
                raise InputFileError(pset.file, f"{par.where}.{par.type}.value", e.value,
                                     f"{model}.{e.name} {e.allowed}") from None
            where = f"parameters[{key!r}]" if key else \
                f"parameters (giving {model}.{e.name})"
            raise InputFileError(file, where, e.value, e.allowed) from None
        params[model] = p
        coerced = param_values(p)
        values[model] = {n: coerced[n] for n in given}
    return values, params, bound


def _profiles(file: Path, data: dict, system: SystemStructure, classes: dict[str, type]) -> dict:
    """``{element: ParameterSet}`` of the scenario's ``profiles`` (see the module docstring)."""
    raw = data.get("profiles", {})
    root = Path(system.root or Path(system.file).parent)
    if isinstance(raw, str):
        having = {m: raw for m in classes
                  if (root / f"{system.element(m).stem}_{raw}.ssv").is_file()}
        if not having:
            names = sorted({p.stem.split("_", 1)[1] for p in root.glob("*_*.ssv")})
            raise InputFileError(file, "profiles", raw, "a profile some component has: "
                                 + (", ".join(names) or "none next to the SSD"))
        raw = having
    if not isinstance(raw, dict):
        raise InputFileError(file, "profiles", raw,
                             '{"component": "profile name"} or one profile name for all')
    out = {}
    for model, name in raw.items():
        where = f"profiles[{model!r}]"
        if model not in classes:
            raise InputFileError(file, where, model, "one of the components: " + ", ".join(classes))
        stem = system.element(model).stem
        known = sorted(p.stem[len(stem) + 1:] for p in root.glob(f"{stem}_*.ssv"))
        if not isinstance(name, str) or name not in known:
            raise InputFileError(file, where, name, f"a profile of {model} next to the SSD: "
                                 + (", ".join(known) or f"none ({stem}_<name>.ssv)"))
        out[model] = load_ssv(root / f"{stem}_{name}.ssv")
    return out


def _foreign_parameters(file: Path, data: dict, system: SystemStructure,
                        tables: dict[str, VariableTable], classes: dict, parameters: dict,
                        bound: dict) -> None:
    """Check the parameter sets and the scenario's ``parameters`` of every foreign FMU against
    its model description; fill ``bound`` and ``parameters`` with the checked values."""
    raw = data.get("parameters", {})
    for model, table in tables.items():
        if model in classes:
            continue
        bound[model], _ = check_parameter_sets(system.element(model).parameter_sets, table,
                                               model)
        checked = {}
        for fmi_name, value in parameters.get(model, {}).items():
            key = next((k for k in raw if k == f"{model}.{fmi_name}"
                        or (k == f"{model}.{fmi_name.split('[', 1)[0]}"
                            and isinstance(raw[k], list))), f"{model}.{fmi_name}")
            where = f"parameters[{key!r}]"
            var = table.get(fmi_name)
            if var is None or not var.settable:
                raise InputFileError(file, where, f"{model}.{fmi_name}",
                                     f"a parameter or input of {model} that is not constant: "
                                     + (names_text(table.settable) or "it has none"))
            checked[fmi_name], allowed = check_value(var, value, f"{model}.{fmi_name}")
            if allowed is not None:
                raise InputFileError(file, where, value, allowed)
        parameters[model] = checked
