"""Open an SSP archive (``.ssp``) safely.

:func:`open_ssp` extracts an archive into a folder after checking every entry first: no absolute
path, nothing that lands outside the folder (``..``), no backslash, no duplicate, no symlink or
other special file, no encryption, at most :data:`MAX_ENTRIES` entries and :data:`MAX_BYTES`
bytes in all (counted while extracting too, so a lying size header cannot get past). A bad
archive leaves nothing behind. Errors are :class:`InputFileError` naming the archive, the entry
and what is allowed.
"""
from __future__ import annotations

import re
import shutil
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from ..errors import InputFileError

__all__ = ["MAX_BYTES", "MAX_ENTRIES", "open_ssp"]

#: largest total uncompressed size open_ssp extracts, bytes
MAX_BYTES = 512 * 2**20
#: most entries open_ssp accepts
MAX_ENTRIES = 10_000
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
