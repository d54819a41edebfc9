"""Validate and describe built FMUs: fmpy's checks plus what fmpy does not check (the
capability flags the build sets, the experiment, the shipped code, units, the model structure),
and a report of a valid FMU's units, dependencies and binary.

    quadfdi validate FMU ...                            (problems, else units and structure)
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Iterable
from xml.etree import ElementTree as ET

from . import native
from .build import BUILD_OPTIONS, NAMES_FILE

__all__ = ["validate_fmus", "describe_fmu", "create_validate_parser"]


def _package_problems(path: Path) -> list[str]:
    """What fmpy does not check: capability flags, experiment, and the shipped code."""
    problems = []
    with zipfile.ZipFile(path) as zf:
        files = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
        cosim = root.find("CoSimulation")
        for option, value in BUILD_OPTIONS.items():
            got = cosim.get(option) if cosim is not None else None
            if got != str(value).lower():
                problems.append(f"CoSimulation/@{option} is {got!r}, expected "
                                f"{str(value).lower()!r}")
        if root.find("DefaultExperiment") is None:
            problems.append("no DefaultExperiment")
        for must in ("resources/slavemodule.txt", f"resources/{NAMES_FILE}",
                     "resources/requirements.txt"):
            if must not in files:
                problems.append(f"{must} is missing")
        if problems:
            return problems
        module = zf.read("resources/slavemodule.txt").decode().strip()
        names = json.loads(zf.read(f"resources/{NAMES_FILE}"))
        for must in (f"resources/{module}.py", f"resources/{names['fmu_package']}/adapter.py",
                     f"resources/{names['components']}/__init__.py"):
            if must not in files:
                problems.append(f"{must} is missing")
        top = {f.split("/")[1] for f in files if f.startswith("resources/") and f.count("/") > 1}
        for shadowable in ("components", "quadfdi", "fmus"):
            if shadowable in top:
                problems.append(f"resources/{shadowable}/ can be shadowed by a host package")
        svs = root.find("ModelVariables").findall("ScalarVariable")
        problems += [f"Real variable {sv.get('name')} has no unit" for sv in svs
                     if sv[0].tag == "Real" and not sv[0].get("unit")]
        for u in root.find("ModelStructure").iter("Unknown"):
            for d in (u.get("dependencies") or "").split():
                if svs[int(d) - 1].get("causality") not in ("input", "parameter"):
                    problems.append(f"{svs[int(u.get('index')) - 1].get('name')} depends on "
                                    f"{svs[int(d) - 1].get('name')}, which is not a known")
    return problems


def describe_fmu(path: str | os.PathLike) -> list[str]:
    """What ``quadfdi validate`` reports of a valid FMU: its units, its model structure (what
    each output depends on in initialization and at communication points) and the Linux binary
    a host loads."""
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
        names = json.loads(zf.read(f"resources/{NAMES_FILE}"))
        files = set(zf.namelist())
    svs = root.find("ModelVariables").findall("ScalarVariable")
    reals = [sv for sv in svs if sv[0].tag == "Real"]
    units = {sv[0].get("unit") for sv in reals if sv[0].get("unit")}
    lines = [f"units: {sum(bool(sv[0].get('unit')) for sv in reals)} of {len(reals)} Real "
             f"variables ({len(units)} units: {', '.join(sorted(units))})"]
    ms = root.find("ModelStructure")
    name = {i: sv.get("name") for i, sv in enumerate(svs, start=1)}
    outs = ms.find("Outputs")
    feed = [u for u in (outs if outs is not None else []) if u.get("dependencies") != ""]
    n_out = len(list(outs)) if outs is not None else 0
    lines.append(f"outputs at communication points: {n_out} "
                 + ("depend on no input (no direct feedthrough)" if not feed else
                    f"of which {len(feed)} depend on inputs"))
    init = ms.find("InitialUnknowns")
    pairs = [(name[int(u.get("index"))], None if u.get("dependencies") is None else
              tuple(name[int(d)] for d in u.get("dependencies").split()))
             for u in (init if init is not None else [])]
    causality = {sv.get("name"): sv.get("causality") for sv in svs}
    lines.append("in initialization:")
    for outputs, deps in _dependency_lines(pairs):
        if deps is None:
            what = "every input and parameter (not declared)"
        elif not deps:
            what = "nothing"
        else:
            ins = [d for d in deps if causality.get(d, "input") == "input"]
            pars = [d for d in deps if causality.get(d) == "parameter"
                    or (d.endswith("[i]") and causality.get(d[:-3] + "[1]") == "parameter")]
            ins = [d for d in ins if d not in pars]
            what = "; ".join(filter(None, (
                f"inputs {_compact(ins)}" if ins else "no input",
                f"parameters {_compact(pars)}" if pars else "")))
        lines.append(f"  {outputs} <- {what}")
    ident = root.find("CoSimulation").get("modelIdentifier")
    if names.get("native") == "quadfdi" and f"binaries/linux64/{native.INNER}" in files:
        lines.append(f"linux64: the native layer (binaries/linux64/{ident}.so loads a Python "
                     "itself; any FMI host)")
    else:
        lines.append(f"linux64: pythonfmu's binary alone (binaries/linux64/{ident}.so; Python "
                     "hosts only)")
    return lines


def validate_fmus(paths: Iterable[str | os.PathLike]) -> dict[Path, list[str]]:
    """``{path: problems}``: fmpy's ``validate_fmu`` plus :func:`_package_problems`.

    An empty list means the FMU is valid.
    """
    from fmpy.validation import validate_fmu

    out: dict[Path, list[str]] = {}
    for p in map(Path, paths):
        if not p.is_file():
            out[p] = [f"{p} does not exist"]
            continue
        problems = list(validate_fmu(str(p)))
        if not problems:
            problems = _package_problems(p)
        out[p] = problems
    return out


def _split(name: str) -> tuple[str, int | None]:
    base, _, rest = name.partition("[")
    return (base, int(rest[:-1])) if rest[:-1].isdigit() else (name, None)


def _compact(names) -> str:
    """``eta[1], eta[2], eta[3], g`` -> ``eta[1..3], g``: runs of a vector's elements."""
    out: list[str] = []
    run: list = []  # [base, first, last]
    for n in names:
        base, i = _split(n)
        if run and i is not None and base == run[0] and i == run[2] + 1:
            run[2] = i
            continue
        if run:
            out.append(f"{run[0]}[{run[1]}]" if run[1] == run[2] else
                       f"{run[0]}[{run[1]}..{run[2]}]")
            run = []
        if i is None:
            out.append(n)
        else:
            run = [base, i, i]
    if run:
        out.append(f"{run[0]}[{run[1]}]" if run[1] == run[2] else f"{run[0]}[{run[1]}..{run[2]}]")
    return ", ".join(out)


def _dependency_lines(pairs: list[tuple[str, tuple | None]]) -> list[tuple[str, tuple | None]]:
    """``(outputs, dependencies)`` lines of a report: a vector whose element i depends on the
    same things with element i of other vectors is one line (``eta[i] <- eta0[i]``); lines
    with the same dependencies merge."""
    bases: dict[str, list] = {}
    for out, deps in pairs:
        bases.setdefault(_split(out)[0], []).append((out, deps))
    lines: list[tuple[list[str], tuple | None]] = []
    for base, items in bases.items():
        symbolic = []
        for out, deps in items:
            i = _split(out)[1]
            symbolic.append(None if deps is None or i is None else tuple(
                f"{_split(d)[0]}[i]" if _split(d)[1] == i else d for d in deps))
        if len(items) > 1 and symbolic[0] is not None and all(x == symbolic[0] for x in symbolic) \
                and any(d.endswith("[i]") for d in symbolic[0]):
            lines.append(([f"{base}[i]"], symbolic[0]))
            continue
        for out, deps in items:
            if lines and lines[-1][1] == deps:
                lines[-1][0].append(out)
            else:
                lines.append(([out], deps))
    merged: list[tuple[list[str], tuple | None]] = []
    for outs, deps in lines:
        if merged and merged[-1][1] == deps:
            merged[-1][0].extend(outs)
        else:
            merged.append((list(outs), deps))
    return [(_compact(outs), deps) for outs, deps in merged]


# --- command line -----------------------------------------------------------------------------
def create_validate_parser(parser) -> None:
    """``quadfdi validate FMU ...``."""
    parser.add_argument("fmus", nargs="+", metavar="FMU", type=Path)
    parser.set_defaults(command=validate_command)


def validate_command(args) -> int:
    """0 every FMU is valid, 2 one is not."""
    bad = 0
    for path, problems in validate_fmus(args.fmus).items():
        print(f"{path}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
        for p in problems:
            print(f"  - {p}")
        if not problems:
            for line in describe_fmu(path):
                print(f"  {line}")
        bad += bool(problems)
    return 0 if bad == 0 else 2
