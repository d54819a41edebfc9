"""SSP archives (``.ssp``): pack the project's system with its FMUs, and open one safely.

    python -m quadfdi.orchestrator.ssp [--ssd-dir ssp] [--fmu-dir build/fmus]
                                       [--out build/quadfdi.ssp] [--allow-missing-fmus]

:func:`pack_ssp` writes ``SystemStructure.ssd``, every ``.ssv`` the SSD binds, and
``resources/<name>.fmu`` for each component (the SSD's ``source``, taken from ``fmu_dir``) into a
zip with fixed timestamps and permissions, so the same inputs give the same bytes. A missing FMU
is an error naming it unless ``allow_missing_fmus``.

:func:`open_ssp` extracts an archive into a folder after checking every entry first: no absolute
path, nothing that lands outside the folder (``..``), no backslash, no duplicate, no symlink or
other special file, no encryption, at most :data:`MAX_ENTRIES` entries and :data:`MAX_BYTES`
bytes in all (counted while extracting too, so a lying size header cannot get past). A bad
archive leaves nothing behind. Errors are :class:`InputFileError` naming the archive, the entry
and what is allowed.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import stat
import sys
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import Sequence

from .errors import InputFileError, QuadfdiError

__all__ = ["MAX_BYTES", "MAX_ENTRIES", "pack_ssp", "open_ssp", "main"]

#: largest total uncompressed size open_ssp extracts, bytes
MAX_BYTES = 512 * 2**20
#: most entries open_ssp accepts
MAX_ENTRIES = 10_000
_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest zip timestamp: reproducible archives
_CHUNK = 1 << 16


def _entry_problem(name: str) -> str | None:
    if not name or "\x00" in name or not PurePosixPath(name).parts:
        return "a non-empty entry name"
    if "\\" in name:
        return "an entry name with forward slashes only"
    if name.startswith("/") or re.match(r"[A-Za-z]:", name):
        return "a relative entry path (no absolute path)"
    if ".." in PurePosixPath(name).parts:
        return "an entry path inside the archive's folder (no '..')"
    return None


def open_ssp(path: str | Path, dest: str | Path | None = None, *, max_bytes: int = MAX_BYTES,
             max_entries: int = MAX_ENTRIES) -> Path:
    """Extract the archive at ``path`` into ``dest`` (default: a new temporary folder, which the
    caller removes); returns the folder. Every entry is checked before anything is written; see
    the module docstring."""
    archive = Path(path)
    try:
        z = zipfile.ZipFile(archive)
    except FileNotFoundError:
        raise InputFileError(archive, "(file)", str(archive), "an existing .ssp archive") from None
    except (zipfile.BadZipFile, OSError) as e:
        raise InputFileError(archive, "(archive)", str(archive),
                             f"a zip archive ({e})") from None
    with z:
        infos = z.infolist()
        if len(infos) > max_entries:
            raise InputFileError(archive, "(archive)", f"{len(infos)} entries",
                                 f"at most {max_entries} entries")
        total = 0
        seen: set[str] = set()
        for info in infos:
            name = info.filename
            problem = _entry_problem(name)
            if problem:
                raise InputFileError(archive, f"entry[{name!r}]", name, problem)
            kind = stat.S_IFMT(info.external_attr >> 16)
            if kind == stat.S_IFLNK:
                raise InputFileError(archive, f"entry[{name!r}]", "a symbolic link",
                                     "regular files and folders only (no symlinks)")
            if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
                raise InputFileError(archive, f"entry[{name!r}]", f"file type {oct(kind)}",
                                     "regular files and folders only")
            if info.flag_bits & 0x1:
                raise InputFileError(archive, f"entry[{name!r}]", "encrypted",
                                     "unencrypted entries")
            norm = PurePosixPath(name).as_posix()
            if norm in seen:
                raise InputFileError(archive, f"entry[{name!r}]", name, "each entry once")
            seen.add(norm)
            total += info.file_size
            if total > max_bytes:
                raise InputFileError(archive, "(archive)", f"more than {total} bytes",
                                     f"at most {max_bytes} bytes uncompressed in all")
        made = dest is None
        folder = Path(tempfile.mkdtemp(prefix="quadfdi-ssp-")) if made else Path(dest)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            _extract(archive, z, infos, folder.resolve(), max_bytes)
        except BaseException:
            if made:
                shutil.rmtree(folder, ignore_errors=True)
            raise
    return folder


def _extract(archive: Path, z: zipfile.ZipFile, infos, folder: Path, max_bytes: int) -> None:
    written = 0
    for info in infos:
        target = (folder / info.filename).resolve()
        if target != folder and folder not in target.parents:  # belt and braces
            raise InputFileError(archive, f"entry[{info.filename!r}]", info.filename,
                                 "an entry path inside the archive's folder")
        try:
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with z.open(info) as src, open(target, "xb") as out:
                while chunk := src.read(_CHUNK):
                    written += len(chunk)
                    if written > max_bytes:
                        raise InputFileError(archive, f"entry[{info.filename!r}]",
                                             f"more than {max_bytes} bytes",
                                             f"at most {max_bytes} bytes uncompressed in all")
                    out.write(chunk)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as e:
            raise InputFileError(archive, f"entry[{info.filename!r}]", info.filename,
                                 f"an intact, readable zip entry ({e})") from None
        except OSError as e:  # a file where a folder should be, or the other way round
            raise InputFileError(archive, f"entry[{info.filename!r}]", info.filename,
                                 f"entries that do not collide with each other ({e})") from None


def pack_ssp(ssd_dir: str | Path = "ssp", fmu_dir: str | Path = "build/fmus",
             out: str | Path = "build/quadfdi.ssp", *, allow_missing_fmus: bool = False) -> Path:
    """Write the SSP archive ``out`` from the system at ``ssd_dir`` (checked with
    :func:`.ssd.load_ssd`) and the FMUs in ``fmu_dir`` (``<fmu_dir>/<name>.fmu`` for the
    source ``resources/<name>.fmu``); returns ``out``. A missing FMU is an
    :class:`InputFileError` unless ``allow_missing_fmus`` (then it is left out)."""
    from .ssd import SSD_FILE, load_ssd, relative_source

    system = load_ssd(ssd_dir)
    entries: dict[str, Path] = {SSD_FILE: system.ssd_path}
    for el in system.elements:
        for b in el.bindings:
            if b.source:  # a source inside the folder: load_ssd checked it
                rel = relative_source(b.source).as_posix()
                entries.setdefault(rel, system.root / rel)
    fmu_dir = Path(fmu_dir)
    for el in system.elements:
        rel = relative_source(el.source)
        if rel is None:
            raise InputFileError(system.file, f"Component[{el.name}].source", el.source,
                                 "a relative path inside the archive, e.g. resources/<name>.fmu")
        fmu = fmu_dir / rel.name
        if not fmu.is_file():
            if allow_missing_fmus:
                continue
            raise InputFileError(fmu, f"Component[{el.name}].source", el.source,
                                 f"an FMU built at {fmu} (make fmus), or allow missing FMUs "
                                 "(--allow-missing-fmus)")
        entries[rel.as_posix()] = fmu
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    try:
        with zipfile.ZipFile(partial, "w") as z:
            for name, src in entries.items():
                info = zipfile.ZipInfo(name, date_time=_DATE)
                info.external_attr = (stat.S_IFREG | 0o644) << 16
                info.create_system = 3  # unix, so the mode above is read as one
                info.compress_type = zipfile.ZIP_STORED if name.endswith(".fmu") \
                    else zipfile.ZIP_DEFLATED
                z.writestr(info, src.read_bytes())
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadfdi.orchestrator.ssp``: 0 written, 2 a bad or missing input (one line on
    stderr)."""
    parser = argparse.ArgumentParser(prog="python -m quadfdi.orchestrator.ssp",
                                     description="Pack the system (SSD, .ssv files) and its FMUs "
                                     "into one .ssp archive.")
    parser.add_argument("--ssd-dir", default="ssp", help="system folder (default: %(default)s)")
    parser.add_argument("--fmu-dir", default="build/fmus",
                        help="folder of the built FMUs (default: %(default)s)")
    parser.add_argument("--out", default="build/quadfdi.ssp",
                        help="archive to write (default: %(default)s)")
    parser.add_argument("--allow-missing-fmus", action="store_true",
                        help="leave out FMUs that are not built instead of failing")
    args = parser.parse_args(argv)
    try:
        path = pack_ssp(args.ssd_dir, args.fmu_dir, args.out,
                        allow_missing_fmus=args.allow_missing_fmus)
    except QuadfdiError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
