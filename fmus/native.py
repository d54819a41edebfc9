"""The FMUs' own native layer for Linux (``fmus/native/quadfdi_fmi2.c``): build and install.

pythonfmu 0.7's Linux binary does not link libpython, so it loads only into a process that
already has Python (a Python host). The build compiles ``quadfdi_fmi2.c`` once with the
system's C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang``) and puts it into every FMU as
``binaries/linux64/<modelIdentifier>.so``; pythonfmu's binary stays beside it as
``libpythonfmu-export.so``, and the layer forwards every ``fmi2*`` call to it after making sure
the process has a Python (loading and starting one if not: see the C file's header). Forwarding
rather than rebuilding pythonfmu's C++ library against libpython keeps pythonfmu's layer exactly
as it is (so a Python host runs what it ran before), needs only a C compiler, not pythonfmu's
C++ sources, CMake and the Python headers, and gives one place to turn the project's errors
into fmi2Error.

``resources/quadfdi_python.txt`` (:func:`python_record`) records the building Python's shared
library and home; the layer tries it after ``$QUADFDI_LIBPYTHON`` and before a search. Without
a C compiler the FMUs keep pythonfmu's binary as it is, and the build says so
(:data:`NO_COMPILER`).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

__all__ = ["SOURCE", "RECORD", "INNER", "NO_COMPILER", "compiler", "python_record",
           "build_layer", "install_layer"]

#: the C source of the layer
SOURCE = Path(__file__).resolve().parent / "native" / "quadfdi_fmi2.c"
#: the file in an FMU's resources/ that names the Python recorded at build time
RECORD = "quadfdi_python.txt"
#: pythonfmu's binary, renamed, in binaries/linux64/
INNER = "libpythonfmu-export.so"
NO_COMPILER = ("quadfdi build: warning: no C compiler ($CC, cc, gcc or clang): the FMUs keep "
               "pythonfmu's Linux binary, which loads only in a Python host (fmpy, libcosimpy); "
               "install one and rebuild for any FMI host (docs/fmus.md)")
_FLAGS = ["-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", "-Wl,--no-undefined"]


def compiler() -> str | None:
    """The C compiler the build uses: ``$CC`` if set, else the first of cc, gcc, clang on the
    PATH; None when there is none."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env.split()[0]) and env
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def python_record() -> str:
    """The text of ``resources/quadfdi_python.txt`` for the Python running the build: its
    shared libpython (absent for a Python linked statically) and its home (``sys.base_prefix``,
    the installation a virtual environment was made from)."""
    lib = ""
    if sysconfig.get_config_var("Py_ENABLE_SHARED"):
        candidate = Path(sysconfig.get_config_var("LIBDIR") or "") / \
            (sysconfig.get_config_var("INSTSONAME") or "")
        if candidate.is_file():
            lib = str(candidate.resolve())
    return ("# The Python 3 recorded by `quadfdi build`: the FMU's native layer loads it when the\n"
            "# host has no Python of its own; QUADFDI_LIBPYTHON and QUADFDI_PYTHONHOME win.\n"
            f"libpython={lib}\nhome={sys.base_prefix}\n"
            f"version={sys.version_info.major}.{sys.version_info.minor}\n")


def build_layer(out_dir: Path) -> Path | None:
    """Compile the layer into ``out_dir``; None (and :data:`NO_COMPILER` or the compiler's
    message on stderr) when it cannot be compiled here."""
    cc = compiler()
    if cc is None or not sys.platform.startswith("linux"):
        print(NO_COMPILER, file=sys.stderr)
        return None
    out = Path(out_dir) / "quadfdi_fmi2.so"
    proc = subprocess.run([*cc.split(), *_FLAGS, "-o", str(out), str(SOURCE), "-ldl",
                           "-lpthread"], capture_output=True, text=True)
    if proc.returncode != 0 or not out.is_file():
        print(f"quadfdi build: warning: {cc} could not compile {SOURCE.name} (exit "
              f"{proc.returncode}): {proc.stderr.strip()[-1500:]}\n{NO_COMPILER}",
              file=sys.stderr)
        return None
    return out


def install_layer(fmu: Path, model_identifier: str, layer: Path) -> None:
    """Rewrite ``fmu`` in place: pythonfmu's ``binaries/linux64/<id>.so`` becomes
    ``binaries/linux64/libpythonfmu-export.so`` and the layer takes its name."""
    fmu = Path(fmu)
    ours = f"binaries/linux64/{model_identifier}.so"
    with tempfile.NamedTemporaryFile(dir=fmu.parent, suffix=".fmu", delete=False) as tmp:
        tmp_path = Path(tmp.name)
    try:
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp_path, "w",
                                                          zipfile.ZIP_DEFLATED) as dst:
            if ours not in src.namelist():
                raise FileNotFoundError(f"{fmu} has no {ours}")
            for info in src.infolist():
                name = f"binaries/linux64/{INNER}" if info.filename == ours else info.filename
                dst.writestr(_entry(name, info), src.read(info.filename))
            dst.writestr(_entry(ours, src.getinfo(ours)), layer.read_bytes())
        shutil.copymode(fmu, tmp_path)
        shutil.move(tmp_path, fmu)
    finally:
        tmp_path.unlink(missing_ok=True)


def _entry(name: str, like: zipfile.ZipInfo) -> zipfile.ZipInfo:
    """A zip entry named ``name`` with ``like``'s date and permissions (a binary stays
    executable for hosts that unzip with them)."""
    info = zipfile.ZipInfo(name, like.date_time)
    info.external_attr = like.external_attr or (0o755 << 16)
    info.compress_type = zipfile.ZIP_DEFLATED
    return info
