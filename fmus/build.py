"""Build and validate the FMUs: one self-contained FMI 2.0 co-simulation FMU per component.

    python -m quadfdi.fmus.build [--out DIR] [--no-validate] [NAME ...]

``<out>/<name>.fmu`` (the SSD's ``resources/<name>.fmu``) carries in ``resources/``::

    quadfdi_<name>.py               the wrapper; pythonfmu imports it by this name
    quadfdi_fmu_support_<tag>.py    fmus/quadfdi_fmu_support.py
    quadfdi_components_<tag>/       a copy of components/*.py
    quadfdi_fmu.json                the two names above, the component, the build's digest
    requirements.txt                the third-party packages the component imports
    pythonfmu/                      pythonfmu's Python side (added by its builder)

``<tag>`` is ``<name>_<digest>``, the digest covering everything shipped, so neither another FMU
(of this build or another), nor a host that imported ``quadfdi`` or a ``components`` package,
can shadow an FMU's code. Each FMU is built by pythonfmu's ``FmuBuilder`` in a child process
(the builder changes ``sys.path`` and ``sys.modules``), with the flags of ``pythonfmu build
--no-variable-step --handle-state --serialize-state``, and then completed by
:func:`.model_description.finish_fmu` (units, exact start values, ranges, model structure).
"""
from __future__ import annotations

import argparse
import ast
import hashlib
import importlib
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterable, Sequence
from xml.etree import ElementTree as ET

__all__ = ["FMU_NAMES", "BuildError", "build_fmus", "validate_fmus", "main"]

#: the components that have an FMU wrapper, in SSD order
FMU_NAMES = ("plant", "controller", "detector", "trajectory", "wind")

_HERE = Path(__file__).resolve().parent
_SUPPORT = _HERE / "quadfdi_fmu_support.py"
_NAMES_FILE = "quadfdi_fmu.json"
# pythonfmu's FMI2_MODEL_OPTIONS: what these FMUs can do
_OPTIONS = {
    "needsExecutionTool": True,   # a Python interpreter runs the model
    "canHandleVariableCommunicationStepSize": False,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}


class BuildError(RuntimeError):
    """An FMU could not be built; the message names it and carries the builder's output."""


def _components_dir() -> Path:
    from .. import components
    return Path(components.__file__).resolve().parent


def _component_module(name: str) -> str:
    from ..components import component_class
    return component_class(name).__module__.rsplit(".", 1)[-1]


# --- requirements ---------------------------------------------------------------------------
def _imports(path: Path) -> tuple[set[str], set[str]]:
    """(top-level absolute imports, sibling modules imported relatively) anywhere in ``path``."""
    absolute, relative = set(), set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            absolute.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                absolute.add(node.module.split(".")[0])
            elif node.module:
                relative.add(node.module.split(".")[0])
            else:
                relative.update(a.name for a in node.names)
    return absolute, relative


def _third_party(name: str) -> list[str]:
    """Requirement lines for what the wrapper, the support module and the component import."""
    pkg = _components_dir()
    todo = ["__init__", "base", _component_module(name)]
    seen: set[str] = set()
    found, _ = _imports(_SUPPORT)
    found |= _imports(_HERE / f"quadfdi_{name}.py")[0]
    while todo:
        mod = todo.pop()
        if mod in seen or not (pkg / f"{mod}.py").exists():
            continue
        seen.add(mod)
        absolute, relative = _imports(pkg / f"{mod}.py")
        found |= absolute
        todo.extend(relative)
    found -= set(sys.stdlib_module_names) | {"__future__", "pythonfmu"}
    dists = importlib.metadata.packages_distributions()
    try:
        specs = importlib.metadata.requires("quadfdi") or []
    except importlib.metadata.PackageNotFoundError:
        specs = []
    lines = []
    for top in sorted(found):
        dist = (dists.get(top) or [top])[0]
        spec = next((s for s in specs if "extra" not in s and re.split(r"[<>=!~;\[ ]", s, 1)[0]
                     .lower().replace("_", "-") == dist.lower().replace("_", "-")), dist)
        lines.append(spec.strip())
    return lines


# --- staging --------------------------------------------------------------------------------
def _stage(name: str, root: Path) -> Path:
    """The folder from which ``name``'s FMU is built: wrapper, support, components, names."""
    wrapper = _HERE / f"quadfdi_{name}.py"
    if not wrapper.exists():
        raise BuildError(f"no FMU wrapper {wrapper} for component {name!r}; "
                         f"known: {', '.join(FMU_NAMES)}")
    comp_files = sorted(p for p in _components_dir().glob("*.py"))
    reqs = _third_party(name)
    requirements = ("\n".join(reqs) + "\n") if reqs else \
        f"# the {name} FMU imports only the Python standard library\n"
    import pythonfmu
    digest = hashlib.sha256()
    for p in [wrapper, _SUPPORT, *comp_files]:
        digest.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    digest.update(f"pythonfmu {pythonfmu.__version__}\0{requirements}".encode())
    tag = f"{name}_{digest.hexdigest()[:10]}"
    names = {
        "component": name,
        "support": f"quadfdi_fmu_support_{tag}",
        "components": f"quadfdi_components_{tag}",
        "digest": digest.hexdigest(),
        "guid": str(uuid.uuid5(uuid.NAMESPACE_URL, f"quadfdi-fmu:{digest.hexdigest()}")),
        "pythonfmu": pythonfmu.__version__,
    }
    stage = root / name
    stage.mkdir(parents=True)
    shutil.copy2(wrapper, stage / wrapper.name)
    shutil.copy2(_SUPPORT, stage / f"{names['support']}.py")
    pkg = stage / names["components"]
    pkg.mkdir()
    for p in comp_files:
        shutil.copy2(p, pkg / p.name)
    (stage / _NAMES_FILE).write_text(json.dumps(names, indent=2) + "\n")
    (stage / "requirements.txt").write_text(requirements)
    return stage


def _build_staged(stage: Path, dest: Path) -> None:
    """In a child process: pythonfmu's builder on a staged folder, then the post-build step."""
    from pythonfmu.builder import FmuBuilder, get_model_class

    from .model_description import finish_fmu

    names = json.loads((stage / _NAMES_FILE).read_text())
    script = stage / f"quadfdi_{names['component']}.py"
    files = [p for p in stage.iterdir() if p != script and p.name != "__pycache__"]
    FmuBuilder.build_FMU(script, dest=dest, project_files=files, **_OPTIONS)
    slave = get_model_class(script)(instance_name="quadfdi-build", resources=str(stage))
    finish_fmu(dest, slave.variable_metadata(), description=slave.description,
               guid=names["guid"])


def _build_one(name: str, out: Path, stage: Path) -> Path:
    final = out / f"{name}.fmu"
    partial = out / f".{name}.partial.fmu"
    partial.unlink(missing_ok=True)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run(
        [sys.executable, "-m", "quadfdi.fmus.build", "--staged", str(stage), str(partial)],
        cwd=stage, env=env, capture_output=True, text=True)
    if proc.returncode != 0 or not partial.exists():
        partial.unlink(missing_ok=True)
        raise BuildError(f"building {final} failed (exit {proc.returncode}):\n"
                         f"{proc.stderr.strip() or proc.stdout.strip()}")
    os.replace(partial, final)
    return final


def build_fmus(out_dir: str | os.PathLike = "build/fmus",
               names: Iterable[str] | None = None) -> list[Path]:
    """Build ``<out_dir>/<name>.fmu`` for each of ``names`` (default: :data:`FMU_NAMES`).

    Returns the FMU paths in the order of ``names``. Raises :class:`BuildError` naming the
    FMU and carrying the builder's message; an FMU that failed leaves no file behind.
    """
    names = list(FMU_NAMES if names is None else names)
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise BuildError(f"no FMU named {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(FMU_NAMES)}")
    out = Path(out_dir).resolve()  # the builder runs in the staging folder
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="quadfdi_fmus_") as tmp:
        # staging parses the components with ast: in this thread only (CPython 3.11's ast
        # constructor is not thread-safe: "AST constructor recursion depth mismatch")
        stages = [_stage(n, Path(tmp)) for n in names]
        with ThreadPoolExecutor(max_workers=max(1, min(len(names), os.cpu_count() or 1))) as ex:
            futures = [ex.submit(_build_one, n, out, st) for n, st in zip(names, stages)]
            return [f.result() for f in futures]


# --- validation -----------------------------------------------------------------------------
def _package_problems(path: Path) -> list[str]:
    """What fmpy does not check: capability flags, experiment, and the shipped code."""
    problems = []
    with zipfile.ZipFile(path) as zf:
        files = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
        cosim = root.find("CoSimulation")
        for option, value in _OPTIONS.items():
            got = cosim.get(option) if cosim is not None else None
            if got != str(value).lower():
                problems.append(f"CoSimulation/@{option} is {got!r}, expected "
                                f"{str(value).lower()!r}")
        if root.find("DefaultExperiment") is None:
            problems.append("no DefaultExperiment")
        for must in ("resources/slavemodule.txt", f"resources/{_NAMES_FILE}",
                     "resources/requirements.txt"):
            if must not in files:
                problems.append(f"{must} is missing")
        if problems:
            return problems
        module = zf.read("resources/slavemodule.txt").decode().strip()
        names = json.loads(zf.read(f"resources/{_NAMES_FILE}"))
        for must in (f"resources/{module}.py", f"resources/{names['support']}.py",
                     f"resources/{names['components']}/__init__.py"):
            if must not in files:
                problems.append(f"{must} is missing")
        top = {f.split("/")[1] for f in files if f.startswith("resources/") and f.count("/") > 1}
        for shadowable in ("components", "quadfdi", "fmus"):
            if shadowable in top:
                problems.append(f"resources/{shadowable}/ can be shadowed by a host package")
    return problems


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


# --- command line ---------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadfdi.fmus.build``: 0 built (and valid), 1 a build failed or is invalid."""
    parser = argparse.ArgumentParser(prog="python -m quadfdi.fmus.build",
                                     description="Build the components' FMUs and validate them.")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build (default: all of {', '.join(FMU_NAMES)})")
    parser.add_argument("--out", default="build/fmus", help="output folder (default: %(default)s)")
    parser.add_argument("--no-validate", action="store_true", help="skip the validation")
    parser.add_argument("--staged", nargs=2, metavar=("STAGE", "FMU"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.staged:
        _build_staged(Path(args.staged[0]), Path(args.staged[1]))
        return 0
    try:
        paths = build_fmus(args.out, args.names or None)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    results = {p: [] for p in paths} if args.no_validate else validate_fmus(paths)
    status = 0
    for p, problems in results.items():
        print(f"{p}  {p.stat().st_size / 1024:.0f} KiB  "
              f"{'built' if args.no_validate else ('valid' if not problems else 'INVALID')}")
        for m in problems:
            print(f"  {m}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
