"""Where an FMU is unpacked for its instances: once per content, kept between runs.

Unpacking is part of loading an FMU (FMI 2.0, section 2.1: the importer extracts the archive and
hands ``fmuResourceLocation`` to the instance). Unpacked afresh per instance and removed after
it, the six FMUs of the quadrotor cost a cosim run 0.07-0.15 s before its first step (510 files,
the FMUs carry their modules and bytecode) and their removal after the last; a campaign paid it
per case. :func:`unpack` unpacks an FMU once into a folder named by the SHA-256 of the archive's
bytes under the cache folder (:func:`cache_folder`) and gives every later instance, in this or
any process, that folder: the same bytes give the same files, so a rebuilt FMU gets a folder of
its own and a stale one is never used.

* The folder appears whole or not at all: the archive is unpacked into a ``.unpacking-*``
  folder beside it, which is renamed (one atomic step on one file system). Two processes that
  unpack the same FMU at once both unpack it; the first rename wins, the other uses it.
* An entry without its ``modelDescription.xml`` (cleared by hand) is unpacked again.
* The cache keeps the :data:`KEEP` entries used last (a use touches the folder), and removes
  unpacking folders left by a process that died more than an hour ago.
* An FMU whose model description says ``canBeInstantiatedOnlyOncePerProcess`` gets a folder of
  its own per instance, removed after it, as before: a second copy of its binary is the only way
  a second instance can run in one process.
* ``QUADFDI_FMU_CACHE``: the cache folder (default ``$XDG_CACHE_HOME/quadfdi/unpacked``, else
  ``~/.cache/quadfdi/unpacked``; beside, not in, the installed package's FMU build folder
  ``~/.cache/quadfdi/fmus``); ``0`` or an empty value: no cache, every instance unpacks its
  own copy. A cache folder that cannot be created or written means the same.

Instances of one FMU in one process then load one copy of its binary, which the standard allows
unless the FMU says otherwise (the flag above).

:func:`model_description` keeps fmpy's reading of an entry's ``modelDescription.xml`` beside it,
pickled, by fmpy's version: loading it takes 0.011 s for the six FMUs, reading them 0.037 s
(with the schema validation, already done for these bytes).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import shutil
import tempfile
import time
from pathlib import Path

__all__ = ["unpack", "model_description", "cache_folder", "CACHE_ENV", "KEEP"]

#: the environment variable naming the cache folder ("0" or empty: no cache)
CACHE_ENV = "QUADFDI_FMU_CACHE"
#: unpacked FMUs kept, the ones used last
KEEP = 32
# an unpacking folder older than this (s) belongs to a process that died
_ABANDONED = 3600.0


def cache_folder() -> Path | None:
    """The folder of unpacked FMUs (created, private to the user), or None: no cache."""
    value = os.environ.get(CACHE_ENV)
    if value is not None and value.strip() in ("", "0"):
        return None
    if value:
        root = Path(value).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                ".cache")
        root = Path(base) / "quadfdi" / "unpacked"
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    return root if os.access(root, os.W_OK | os.X_OK) else None


def unpack(path: str | Path, name: str, private: bool = False) -> tuple[Path, bool]:
    """The folder the FMU at ``path`` is unpacked in for an instance named ``name``, and whether
    it is shared (the cache's: kept after the instance) or the instance's own (``private``, no
    cache, or a cache that failed: the caller removes it)."""
    from fmpy import extract

    root = None if private else cache_folder()
    if root is not None:
        try:
            return _cached(root, Path(path), extract), True
        except OSError:
            pass  # a cache that cannot be used: the instance's own copy, as without one
    folder = tempfile.mkdtemp(prefix=f"quadfdi-{name}-")
    try:
        extract(str(path), unzipdir=folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return Path(folder), False


def _cached(root: Path, path: Path, extract) -> Path:
    entry = root / _sha256(path)
    if not (entry / "modelDescription.xml").is_file():
        if entry.exists():  # cleared by hand: unpacked again
            shutil.rmtree(entry, ignore_errors=True)
        work = tempfile.mkdtemp(prefix=".unpacking-", dir=root)
        try:
            extract(str(path), unzipdir=work)
            try:
                os.rename(work, entry)
            except OSError:  # another process renamed its copy first
                if not (entry / "modelDescription.xml").is_file():
                    raise
        finally:
            shutil.rmtree(work, ignore_errors=True)  # gone after the rename
        _evict(root, entry)
    os.utime(entry)  # its last use
    return entry


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _evict(root: Path, keep: Path) -> None:
    """Remove the entries beyond the :data:`KEEP` used last, and abandoned unpacking folders."""
    entries, now = [], time.time()
    for p in root.iterdir():
        try:
            used = p.stat().st_mtime
        except OSError:
            continue
        if p.name.startswith(".unpacking-"):
            if now - used > _ABANDONED:
                shutil.rmtree(p, ignore_errors=True)
        elif p.is_dir() and p != keep:
            entries.append((used, p))
    entries.sort()
    for _, p in entries[:max(0, len(entries) + 1 - KEEP)]:
        shutil.rmtree(p, ignore_errors=True)


def model_description(path: str | Path, folder: Path, shared: bool):
    """fmpy's model description of the FMU at ``path`` (read from the archive, validated);
    for a ``folder`` of the cache (``shared``), the one kept there from an earlier reading."""
    import fmpy

    if not shared:
        return fmpy.read_model_description(str(path))
    kept = folder / f".model-description-fmpy-{fmpy.__version__}.pickle"
    try:
        with open(kept, "rb") as f:
            return pickle.load(f)
    except Exception:  # noqa: BLE001 - none yet, or unreadable: read the archive
        pass
    md = fmpy.read_model_description(str(path))
    work = kept.with_name(f"{kept.name}.{os.getpid()}")
    try:
        with open(work, "wb") as f:
            pickle.dump(md, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(work, kept)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(work)
    return md
