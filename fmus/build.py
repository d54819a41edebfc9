"""Build the FMUs: one self-contained FMI 2.0 co-simulation FMU per registered component
(:mod:`.validate` checks and describes a built one).

    quadfdi build [--out DIR] [--force] [NAME ...]      (build what is missing or stale)

``<out>/<name>.fmu`` (the SSD's ``resources/<name>.fmu``) carries in ``resources/``::

    quadfdi_<name>.py               the wrapper (fmus/wrapper.py's template); pythonfmu imports it
    quadfdi_fmu_<tag>/              fmus/adapter.py and fmus/pythonfmu07.py: the FMI adapter
    quadfdi_components_<tag>/       a copy of components/*.py
    quadfdi_fmu.json                the two package names, the component, the build's digest
    quadfdi_python.txt              the Python the build ran on (for the native layer)
    requirements.txt                the third-party packages the component imports (none)
    pythonfmu/                      pythonfmu's Python side (added by its builder)
    **/__pycache__/*.pyc            the bytecode of every module for the build's Python
                                    (:mod:`.bytecode`; another Python compiles the sources)

and in ``binaries/linux64/`` the native layer (:mod:`.native`) as ``<ModelIdentifier>.so``,
beside pythonfmu's own binary renamed ``libpythonfmu-export.so`` (or, without a C compiler,
pythonfmu's binary alone, with a warning).

``<tag>`` is ``<name>_<digest>``, the digest covering everything shipped, so neither another FMU
(of this build or another), nor a host that imported ``quadfdi`` or a ``components`` package,
can shadow an FMU's code. The digest also tells a built FMU from a stale one (:func:`stale_fmus`).
Each FMU is built by pythonfmu's ``FmuBuilder`` in a child process (the builder changes
``sys.path`` and ``sys.modules``), with the flags of ``pythonfmu build --no-variable-step
--handle-state --serialize-state``, and then completed by :func:`.model_description.finish_fmu`
(units, exact start values, ranges, the model structure the components declare).
"""
from __future__ import annotations

import ast
import contextlib
import functools
import hashlib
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
from typing import Iterable, Iterator, Sequence

from ..components import component_class, component_names
from ..components.errors import QuadfdiError
from . import native
from .bytecode import add_bytecode
from .wrapper import class_name, wrapper_module, wrapper_source

__all__ = ["FMU_NAMES", "BuildError", "default_fmu_dir", "fmu_digest", "stale_fmus",
           "ensure_fmus", "build_fmus", "create_command_parser", "NAMES_FILE", "BUILD_OPTIONS"]

#: the components that become FMUs: every registered one, in SSD order
FMU_NAMES = component_names()

_HERE = Path(__file__).resolve().parent
_ADAPTER_FILES = ("adapter.py", "pythonfmu07.py")
NAMES_FILE = "quadfdi_fmu.json"
# pythonfmu's FMI2_MODEL_OPTIONS: what these FMUs can do
BUILD_OPTIONS = {
    "needsExecutionTool": True,   # a Python interpreter runs the model
    "canHandleVariableCommunicationStepSize": False,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}


class BuildError(QuadfdiError, RuntimeError):
    """An FMU could not be built; the message names it and carries the builder's output."""

    exit_code = 1  # ``quadfdi build``: a build that failed, not a bad input


def default_fmu_dir() -> Path:
    """Where the project's FMUs are built and looked for: ``$QUADFDI_FMU_DIR`` if set, else
    ``build/fmus`` of the checkout (an editable install), else a cache folder of the user's
    (``$XDG_CACHE_HOME/quadfdi/fmus``, default ``~/.cache``) for an installed package."""
    env = os.environ.get("QUADFDI_FMU_DIR")
    if env:
        return Path(env)
    root = _HERE.parent
    if (root / "pyproject.toml").is_file():
        return root / "build" / "fmus"
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "quadfdi" / "fmus"


def _components_dir() -> Path:
    from .. import components
    return Path(components.__file__).resolve().parent


# --- what an FMU ships ------------------------------------------------------------------------
def _imports(text: str, where: str) -> tuple[set[str], set[str]]:
    """(top-level absolute imports, sibling modules imported relatively) anywhere in ``text``."""
    absolute, relative = _parsed_imports(text, where)
    return set(absolute), set(relative)


#: the file in an FMU folder that keeps the imports the staleness checks found, by the SHA-256
#: of each module's text, so that a text is parsed once and not in every process (the parsing
#: was 0.06-0.12 s of each ``quadfdi run --engine cosim``); written by :func:`stale_fmus`
IMPORTS_CACHE = ".quadfdi-imports.json"
_KNOWN: dict[str, list] = {}  # sha256 -> [absolute, relative] (sorted lists)
_USED: set[str] = set()  # the keys this process looked up: what the file keeps
_PARSED: list[str] = []  # the keys parsed here since the last save: the file is rewritten


@functools.lru_cache(maxsize=256)
def _parsed_imports(text: str, where: str) -> tuple[frozenset, frozenset]:
    """:func:`_imports` of one text, parsed once per process: a staleness check reads the same
    component modules for each of the six FMUs. A text without the word has no import statement
    and is not parsed (the controller's 67 kB table of gains took a third of the parsing); a
    text whose imports the FMU folder's :data:`IMPORTS_CACHE` holds is not parsed either."""
    if "import" not in text:
        return frozenset(), frozenset()
    key = hashlib.sha256(text.encode()).hexdigest()
    _USED.add(key)
    known = _KNOWN.get(key)
    if known is not None:
        return frozenset(known[0]), frozenset(known[1])
    absolute, relative = set(), set()
    for node in _statements(ast.parse(text, where).body):
        if isinstance(node, ast.Import):
            absolute.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                absolute.add(node.module.split(".")[0])
            elif node.module:
                relative.add(node.module.split(".")[0])
            else:
                relative.update(a.name for a in node.names)
    _KNOWN[key] = [sorted(absolute), sorted(relative)]
    _PARSED.append(key)
    return frozenset(absolute), frozenset(relative)


def _load_known(folder: Path) -> None:
    """Add the imports kept in ``folder``'s :data:`IMPORTS_CACHE` (none if it is missing or
    unreadable: then the texts are parsed)."""
    try:
        data = json.loads((folder / IMPORTS_CACHE).read_text())
    except (OSError, ValueError):
        return
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        if (isinstance(value, list) and len(value) == 2
                and all(isinstance(v, list) and all(isinstance(n, str) for n in v)
                        for v in value)):
            _KNOWN.setdefault(key, value)


def _save_known(folder: Path) -> None:
    """After a check that parsed a text, write the imports of the texts it looked up into
    ``folder``'s :data:`IMPORTS_CACHE` (so the file holds the modules as they are, not every
    version they had), replaced in one rename; a folder that cannot take it is left as it is."""
    if not _PARSED or not folder.is_dir():
        return
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=IMPORTS_CACHE, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({k: _KNOWN[k] for k in sorted(_USED)}, f)
        os.replace(tmp, folder / IMPORTS_CACHE)
        _PARSED.clear()
    except OSError:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _statements(body: list) -> Iterator[ast.stmt]:
    """Every statement in ``body`` and in the bodies nested in it (functions, classes, if, try,
    with, loops, match cases): an import is a statement, so the expressions, four fifths of
    the nodes ``ast.walk`` visits, need no visit."""
    todo = list(body)
    while todo:
        node = todo.pop()
        yield node
        for field in node._fields:
            value = getattr(node, field, None)
            if isinstance(value, list) and value and isinstance(value[0], _BLOCKS):
                todo.extend(value)


_BLOCKS = (ast.stmt, ast.excepthandler, ast.match_case)


@functools.lru_cache(maxsize=1)
def _distributions() -> tuple[dict, list[str]]:
    """(import name -> distributions, quadfdi's requirement lines) of this environment, once
    per process: scanning every installed distribution's files took 0.35 s, per FMU, on every
    staleness check (``quadfdi run`` with the cosim engine checks all six). Imported here: only
    an FMU importing a third-party package needs it, and the import took 11 ms of every check."""
    import importlib.metadata

    dists = importlib.metadata.packages_distributions()
    try:
        specs = importlib.metadata.requires("quadfdi") or []
    except importlib.metadata.PackageNotFoundError:
        specs = []
    return dists, specs


def _third_party(name: str, wrapper: str) -> list[str]:
    """Requirement lines for what the wrapper, the adapter and the component import."""
    pkg = _components_dir()
    todo = ["__init__", "instance", component_class(name).__module__.rsplit(".", 1)[-1]]
    seen: set[str] = set()
    found = _imports(wrapper, "wrapper")[0]
    for f in _ADAPTER_FILES:
        found |= _imports((_HERE / f).read_text(), f)[0]
    while todo:
        mod = todo.pop()
        if mod in seen or not (pkg / f"{mod}.py").exists():
            continue
        seen.add(mod)
        absolute, relative = _imports((pkg / f"{mod}.py").read_text(), f"{mod}.py")
        found |= absolute
        todo.extend(relative)
    found -= set(sys.stdlib_module_names) | {"__future__", "pythonfmu"}
    if not found:  # the usual case: no distribution to name, so none to look up
        return []
    dists, specs = _distributions()
    lines = []
    for top in sorted(found):
        dist = (dists.get(top) or [top])[0]
        spec = next((s for s in specs if "extra" not in s and re.split(r"[<>=!~;\[ ]", s, 1)[0]
                     .lower().replace("_", "-") == dist.lower().replace("_", "-")), dist)
        lines.append(spec.strip())
    return lines


def _contents(name: str) -> dict:
    """Everything ``name``'s FMU ships from this tree, and the digest over it."""
    if name not in FMU_NAMES:
        raise BuildError(f"no FMU named {name!r}; known: {', '.join(FMU_NAMES)}")
    import pythonfmu

    from .pythonfmu07 import check_version

    try:
        check_version(pythonfmu.__version__)
    except RuntimeError as e:
        raise BuildError(str(e)) from None
    module = sys.modules[component_class(name).__module__]
    summary = " ".join((module.__doc__ or name).strip().split("\n\n")[0].split())
    wrapper = wrapper_source(name, summary)
    comp_files = sorted(_components_dir().glob("*.py")) + _compiled_components()
    reqs = _third_party(name, wrapper)
    requirements = ("\n".join(reqs) + "\n") if reqs else \
        f"# the {name} FMU imports only the Python standard library\n"
    record = native.python_record()
    # the native layer is shipped only where a C compiler is: one appearing makes FMUs stale
    layer = native.SOURCE.read_bytes() if native.compiler() else b"no compiler"
    digest = hashlib.sha256()
    digest.update(b"wrapper\0" + wrapper.encode() + b"\0")
    for p in [*(_HERE / f for f in _ADAPTER_FILES), *comp_files]:
        digest.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    digest.update(f"pythonfmu {pythonfmu.__version__}\0{requirements}\0{record}\0".encode())
    digest.update(b"native\0" + layer)
    digest.update(b"bytecode\0" + (sys.implementation.cache_tag or "").encode())  # fmus/bytecode.py
    return {"wrapper": wrapper, "components": comp_files, "requirements": requirements,
            "record": record, "digest": digest.hexdigest(), "pythonfmu": pythonfmu.__version__}


def _compiled_components() -> list[Path]:
    """The components' compiled module (``components/_native*.c``, built by the package's
    installation where a C compiler is), when it is there: the FMU ships it beside the Python
    and a host of the same platform steps the compiled functions; elsewhere the import fails
    and the component runs its Python (the same doubles either way)."""
    import importlib.util

    spec = importlib.util.find_spec("quadfdi.components._native")
    origin = Path(spec.origin) if spec is not None and spec.origin else None
    return [origin] if origin is not None and origin.is_file() else []


def fmu_digest(name: str) -> str:
    """The digest an FMU of ``name`` built from this tree now would carry."""
    return _contents(name)["digest"]


def _built_digest(path: Path) -> str | None:
    """The digest recorded in a built FMU, or None when it cannot be read."""
    try:
        with zipfile.ZipFile(path) as zf:
            return json.loads(zf.read(f"resources/{NAMES_FILE}")).get("digest")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def stale_fmus(folder: str | os.PathLike, names: Iterable[str] | None = None) -> list[str]:
    """The names among ``names`` (default all) whose FMU in ``folder`` is missing or was built
    from other sources than this tree's."""
    folder = Path(folder)
    _load_known(folder)
    try:
        return [n for n in (FMU_NAMES if names is None else names)
                if _built_digest(folder / f"{n}.fmu") != fmu_digest(n)]
    finally:
        _save_known(folder)


def _stage(name: str, root: Path, layer: Path | None) -> Path:
    """The folder from which ``name``'s FMU is built: wrapper, adapter, components, names."""
    c = _contents(name)
    tag = f"{name}_{c['digest'][:10]}"
    names = {
        "component": name,
        "fmu_package": f"quadfdi_fmu_{tag}",
        "components": f"quadfdi_components_{tag}",
        "digest": c["digest"],
        "guid": str(uuid.uuid5(uuid.NAMESPACE_URL, f"quadfdi-fmu:{c['digest']}")),
        "pythonfmu": c["pythonfmu"],
        # which Linux binary the host loads: the project's layer, or pythonfmu's (Python hosts)
        "native": "quadfdi" if layer is not None else "pythonfmu",
    }
    stage = root / name
    stage.mkdir(parents=True)
    (stage / f"{wrapper_module(name)}.py").write_text(c["wrapper"])
    adapter = stage / names["fmu_package"]
    adapter.mkdir()
    (adapter / "__init__.py").write_text('"""This FMU\'s FMI adapter (quadfdi fmus/)."""\n')
    for f in _ADAPTER_FILES:
        shutil.copy2(_HERE / f, adapter / f)
    pkg = stage / names["components"]
    pkg.mkdir()
    for p in c["components"]:
        shutil.copy2(p, pkg / p.name)
    (stage / NAMES_FILE).write_text(json.dumps(names, indent=2) + "\n")
    (stage / "requirements.txt").write_text(c["requirements"])
    (stage / native.RECORD).write_text(c["record"])
    return stage


def _build_staged(stage: Path, dest: Path, layer: Path | None) -> None:
    """In a child process: pythonfmu's builder on a staged folder, then the post-build steps
    (model description, native layer)."""
    from pythonfmu.builder import FmuBuilder, get_model_class

    from .model_description import finish_fmu

    names = json.loads((stage / NAMES_FILE).read_text())
    script = stage / f"{wrapper_module(names['component'])}.py"
    files = [p for p in stage.iterdir() if p != script and p.name != "__pycache__"]
    FmuBuilder.build_FMU(script, dest=dest, project_files=files, **BUILD_OPTIONS)
    slave = get_model_class(script)(instance_name="quadfdi-build", resources=str(stage))
    finish_fmu(dest, slave.variable_metadata(), description=slave.description,
               guid=names["guid"])
    if layer is not None:
        native.install_layer(dest, class_name(names["component"]), layer)
    add_bytecode(dest)


def _build_one(name: str, out: Path, stage: Path, layer: Path | None) -> Path:
    final = out / f"{name}.fmu"
    partial = out / f".{name}.partial.fmu"
    partial.unlink(missing_ok=True)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run(
        [sys.executable, "-m", "quadfdi.fmus.build", "--staged", str(stage), str(partial),
         *([str(layer)] if layer is not None else [])],
        cwd=stage, env=env, capture_output=True, text=True)
    if proc.returncode != 0 or not partial.exists():
        partial.unlink(missing_ok=True)
        raise BuildError(f"building {final} failed (exit {proc.returncode}):\n"
                         f"{proc.stderr.strip() or proc.stdout.strip()}")
    os.replace(partial, final)
    return final


def build_fmus(out_dir: str | os.PathLike | None = None,
               names: Iterable[str] | None = None) -> list[Path]:
    """Build ``<out_dir>/<name>.fmu`` (default :func:`default_fmu_dir`) for each of ``names``
    (default: :data:`FMU_NAMES`).

    Returns the FMU paths in the order of ``names``. Raises :class:`BuildError` naming the
    FMU and carrying the builder's message; an FMU that failed leaves no file behind.
    """
    names = list(FMU_NAMES if names is None else names)
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise BuildError(f"no FMU named {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(FMU_NAMES)}")
    out = Path(out_dir if out_dir is not None else default_fmu_dir()).resolve()
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="quadfdi_fmus_") as tmp:
        # staging parses the components with ast: in this thread only (CPython 3.11's ast
        # constructor is not thread-safe: "AST constructor recursion depth mismatch")
        layer = native.build_layer(Path(tmp))
        stages = [_stage(n, Path(tmp), layer) for n in names]
        with ThreadPoolExecutor(max_workers=max(1, min(len(names), os.cpu_count() or 1))) as ex:
            futures = [ex.submit(_build_one, n, out, st, layer) for n, st in zip(names, stages)]
            return [f.result() for f in futures]


def ensure_fmus(out_dir: str | os.PathLike | None = None,
                names: Iterable[str] | None = None) -> list[Path]:
    """Build those of ``names`` (default all) whose FMU in ``out_dir`` is missing or stale;
    returns the FMUs built."""
    out = Path(out_dir if out_dir is not None else default_fmu_dir())
    stale = stale_fmus(out, names)
    return build_fmus(out, stale) if stale else []


# --- command line -----------------------------------------------------------------------------
def create_command_parser(parser) -> None:
    """``quadfdi build [NAME ...] [--out DIR] [--force]``: the options map onto
    :func:`ensure_fmus` / :func:`build_fmus`."""
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build (default: all of {', '.join(FMU_NAMES)})")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder (default: build/fmus of the checkout, or $QUADFDI_FMU_DIR)")
    parser.add_argument("--force", action="store_true",
                        help="build even those that are up to date")
    parser.set_defaults(command=command)


def command(args) -> int:
    """0 built or up to date (a failed build raises BuildError: exit 1)."""
    out = args.out if args.out is not None else default_fmu_dir()
    names = args.names or None
    built = build_fmus(out, names) if args.force else ensure_fmus(out, names)
    for path in built:
        print(f"{path}  {path.stat().st_size // 1024} KiB")
    if not built:
        print(f"{out}: up to date")
    return 0


def _child(argv: Sequence[str]) -> int:
    """``python -m quadfdi.fmus.build --staged STAGE FMU``: the build's own child process."""
    if len(argv) not in (3, 4) or argv[0] != "--staged":
        print("usage: quadfdi build (this module is the FMU build's child process)",
              file=sys.stderr)
        return 2
    _build_staged(Path(argv[1]), Path(argv[2]), Path(argv[3]) if len(argv) == 4 else None)
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
