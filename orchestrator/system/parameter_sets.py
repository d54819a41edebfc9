"""The project's own parameter sets: ``ssp/<set>.ssv`` generated from each registered
component's Params defaults.

    quadfdi params [--write] [--dir DIR]

checks that every set in ``ssp/`` is what the defaults give (exit 1 naming those that differ), or
with ``--write`` writes them. One ``ssv:Parameter`` per FMI name (Real with its unit, Integer),
the units it uses with their SI base units (:func:`..components.units.base_units`),
deterministic to the byte.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from ...components import component_class, component_names, parameter_set_file
from ...components.params import param_meta, param_values
from ...components.units import BASE_UNITS, base_units
from ..paths import SYSTEM_DIR
from .xmlread import SSC_NS, SSV_NS

__all__ = ["ssv_text", "write_parameter_set", "write_all", "stale_files", "profile_file",
           "component_sets",
           "create_command_parser", "command"]


def _real(v: float) -> str:
    return repr(float(v))  # shortest form that reads back to the same double


def ssv_text(params: Any, name: str, description: str = "") -> str:
    """The .ssv document for ``params``: one ssv:Parameter per FMI name (Real with its unit,
    Integer), the units it uses with their SI base units, deterministic to the byte."""
    metas = param_meta(params)
    head = (f'<ssv:ParameterSet version="1.0" name={quoteattr(name)}\n'
            f'    xmlns:ssv="{SSV_NS}"\n    xmlns:ssc="{SSC_NS}"')
    if description:
        head += f"\n    description={quoteattr(description)}"
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<!-- Generated from the defaults of {type(params).__qualname__}; do not edit by "
             "hand: regenerate with `quadfdi params -w`. -->",
             head + ">", "  <ssv:Parameters>"]
    used: list[str] = []
    for fmi_name, value in param_values(params).items():
        meta = metas[fmi_name]
        kind, unit = meta.get("type", "Real"), meta.get("unit", "")
        if kind == "Integer":
            typed = f'<ssv:Integer value="{int(value)}"/>'
        elif kind == "Real":
            if unit:
                base_units(unit)  # UnitError for a unit that cannot be written in SI
            if unit and unit not in used:
                used.append(unit)
            typed = f'<ssv:Real value="{_real(value)}"' + (f" unit={quoteattr(unit)}"
                                                           if unit else "") + "/>"
        else:
            raise ValueError(f"type {kind!r} of {fmi_name} is not allowed: Real | Integer")
        doc = meta.get("doc", "")
        desc = f" description={quoteattr(doc)}" if doc else ""
        lines.append(f"    <ssv:Parameter name={quoteattr(fmi_name)}{desc}>{typed}"
                     "</ssv:Parameter>")
    lines.append("  </ssv:Parameters>")
    if used:
        lines.append("  <ssv:Units>")
        for unit in used:
            exps = base_units(unit)
            attrs = "".join(f' {k}="{exps[k]}"' for k in BASE_UNITS if k in exps)
            lines.append(f"    <ssc:Unit name={quoteattr(unit)}><ssc:BaseUnit{attrs}/></ssc:Unit>")
        lines.append("  </ssv:Units>")
    lines.append("</ssv:ParameterSet>")
    return "\n".join(lines) + "\n"


def profile_file(component: str, profile: str) -> str:
    """The file of a component's named profile (``sensors_outdoor.ssv``)."""
    return f"{component}_{profile}.ssv"


def component_sets(component: str) -> dict[str, Any]:
    """``{file name: Params}`` of every parameter set generated for ``component``: its default
    set, and one per named profile when its class has ``PROFILES`` (``{name: Params}``)."""
    cls = component_class(component)
    profiles = getattr(cls, "PROFILES", {})
    sets = {profile_file(component, name): params for name, params in profiles.items()}
    default = parameter_set_file(component)
    if profiles and default not in sets:
        raise ValueError(f"{component}: its parameter set {default} is none of its profiles")
    sets.setdefault(default, cls.default_params())
    return sets


def _text(file: str, params: Any) -> str:
    doc = (type(params).__doc__ or "").strip().splitlines()
    return ssv_text(params, Path(file).stem, doc[0].strip() if doc else "")


def _default_text(component: str, params: Any = None) -> str:
    cls = component_class(component)
    p = params if params is not None else cls.default_params()
    return _text(parameter_set_file(component), p)


def write_parameter_set(component: str, params: Any = None, folder: str | Path = SYSTEM_DIR,
                        ) -> Path:
    """Write ``folder/<the component's set>`` from ``params`` (default: the component's Params
    defaults); returns the path. The file is rewritten only when its text changes."""
    path = Path(folder) / parameter_set_file(component)
    text = _default_text(component, params)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    return path


def _all_texts() -> dict[str, str]:
    return {file: _text(file, params) for c in component_names()
            for file, params in component_sets(c).items()}


def write_all(folder: str | Path = SYSTEM_DIR) -> list[Path]:
    """Write every registered component's sets (default and profiles); returns the paths. A
    file is rewritten only when its text changes."""
    out = []
    for file, text in _all_texts().items():
        path = Path(folder) / file
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
        out.append(path)
    return out


def stale_files(folder: str | Path = SYSTEM_DIR) -> list[Path]:
    """The sets in ``folder`` that are missing or differ from what :func:`write_all` writes."""
    out = []
    for file, text in _all_texts().items():
        path = Path(folder) / file
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            out.append(path)
    return out


def create_command_parser(parser) -> None:
    """``quadfdi params [--write] [--dir DIR]``."""
    parser.add_argument("-w", "--write", action="store_true",
                        help="write the files (default: check them)")
    parser.add_argument("--dir", type=Path, default=SYSTEM_DIR,
                        help="system folder (default: the project's ssp/)")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 up to date (or written), 1 some set differs from the Params defaults."""
    if args.write:
        for path in write_all(args.dir):
            print(path)
        return 0
    stale = stale_files(args.dir)
    for path in stale:
        print(f"{path}: differs from the Params defaults (run quadfdi params --write)",
              file=sys.stderr)
    return 1 if stale else 0
