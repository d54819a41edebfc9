"""A scenario's parameters (its ``parameters`` and ``profiles`` keys, see :mod:`.scenario`) over
the SSD's parameter sets: for project components through their Params (ranges and cross-field
rules), for foreign FMUs against their model description."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..components.params import ParameterError, names_text, param_names, param_values, with_values
from .errors import InputFileError
from .system.ssd import SystemStructure
from .system.ssv import apply_parameter_sets, check_parameter_sets, load_ssv
from .system.variables import VariableTable, check_value

__all__ = ["component_parameters", "foreign_parameters"]


def component_parameters(file: Path, data: dict, system: SystemStructure,
                         classes: dict[str, type], seed: int | None) -> tuple[dict, dict, dict]:
    """``(values, params, bound)`` of every project component ``classes`` names: the scenario's
    ``parameters`` (by FMI name), its Params after the SSD's parameter sets, its profile and
    those values (checked by the Params and the class), and what the sets bound. A bad value
    names the scenario's field, or the .ssv file that bound it."""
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


def foreign_parameters(file: Path, data: dict, system: SystemStructure,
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
