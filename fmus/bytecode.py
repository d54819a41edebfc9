"""The FMUs' Python compiled to bytecode inside the archive.

A host unpacks an FMU into a fresh folder for every instance (fmpy, libcosim, Ecos), so the
interpreter found no ``__pycache__`` there and compiled every module of the FMU's copy of the
components from source at each instantiation: with them the six FMUs instantiate in 0.10-0.11 s
instead of 0.17-0.20 s on the project's machine (the larger archives unpack 0.03 s slower).
:func:`add_bytecode` puts beside every ``resources/**/*.py`` its
``__pycache__/<stem>.<tag>.pyc`` for the Python the build ran on (``<tag>`` as
``sys.implementation.cache_tag``, ``cpython-311``).

The files are checked against their source's hash (PEP 552, ``checked-hash``), not its time, so
they hold whatever times the host's unzip gives the files, and a source edited inside an unpacked
FMU is compiled again, not shadowed (checking the hash costs the import a read and a SipHash of
the source, against its compilation). Another Python (another tag or another magic number)
ignores them and compiles the sources as before.
"""
from __future__ import annotations

import py_compile
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

__all__ = ["add_bytecode", "bytecode_name"]


def bytecode_name(source: str) -> str:
    """The archive name of the bytecode of the archive's ``source`` (``a/b.py`` ->
    ``a/__pycache__/b.cpython-311.pyc``)."""
    path = PurePosixPath(source)
    return str(path.parent / "__pycache__" / f"{path.stem}.{sys.implementation.cache_tag}.pyc")


def _compiled(name: str, text: bytes, work: Path) -> bytes:
    """The checked-hash bytecode of the source ``text`` shipped as ``name`` (its code objects
    carry ``name`` as their file until the import gives them the unpacked path)."""
    src, out = work / "source.py", work / "out.pyc"
    src.write_bytes(text)
    py_compile.compile(str(src), cfile=str(out), dfile=name, doraise=True,
                       invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
    return out.read_bytes()


def add_bytecode(fmu: str | Path) -> list[str]:
    """Rewrite ``fmu`` in place with the bytecode of each of its ``resources/**/*.py`` (an
    entry already there is kept); returns the names added."""
    if sys.implementation.cache_tag is None:  # an interpreter that caches no bytecode
        return []
    fmu = Path(fmu)
    added = []
    with tempfile.TemporaryDirectory(dir=fmu.parent) as work:
        work = Path(work)
        tmp = work / "rewritten.fmu"
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            names = set(src.namelist())
            for info in src.infolist():
                data = src.read(info.filename)
                dst.writestr(info, data)
                name = info.filename
                if not (name.startswith("resources/") and name.endswith(".py")):
                    continue
                pyc = bytecode_name(name)
                if pyc in names:
                    continue
                entry = zipfile.ZipInfo(pyc, info.date_time)
                entry.external_attr = info.external_attr
                entry.compress_type = zipfile.ZIP_DEFLATED
                dst.writestr(entry, _compiled(name, data, work))
                added.append(pyc)
        shutil.copymode(fmu, tmp)
        shutil.move(tmp, fmu)
    return added
