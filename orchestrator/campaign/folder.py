"""The campaign folder DIR: who holds it, which spec it belongs to, and its filesystem errors.

* ``DIR/campaign.lock``: an advisory lock (:func:`fcntl.flock`, exclusive) that a campaign run
  holds from before its first write into DIR to its end. The kernel releases it when the
  process ends, however it ends (a SIGKILL too), so a lock is never stale; the file itself
  stays. The holder writes its pid, host, start time and command into it, and a second run on
  the same DIR is refused with those (:class:`FolderInUseError`).
* ``DIR/campaign.json``: the spec the folder belongs to, by its digest (:attr:`.spec.Spec.digest`:
  the spec's content but its description, and the base scenario's content). A folder of
  another spec is refused, unless ``restart``: then its campaign files (cases/, progress.jsonl,
  the table, the report) are removed first, and nothing else. A folder written before the
  digest was recorded is taken as it is (each finished case is still checked against its own
  scenario's digest).
* Every OSError on DIR becomes an :class:`OutputFolderError`: one line, exit code 2.
"""
from __future__ import annotations

import contextlib
import errno as errno_codes
import json
import os
import shlex
import socket
import sys
import time
from pathlib import Path

from ..errors import FolderInUseError, OutputFolderError, folder_errors, os_error_text
from .report import REPORT_FILES, REPORT_GLOBS

__all__ = ["CampaignFolder", "folder_errors", "os_error_text", "LOCK_FILE", "INFO_FILE",
           "PROGRESS_FILE", "TABLE_FILES"]

LOCK_FILE = "campaign.lock"
INFO_FILE = "campaign.json"
PROGRESS_FILE = "progress.jsonl"
TABLE_FILES = ("results.csv", "results.parquet")
_FOLDERS = ("cases", "running")  # hold only the campaign's own files (.json, markers)


class CampaignFolder:
    """DIR prepared for a campaign run: created, locked, checked against ``digest`` (or
    cleared with ``restart``) and described in campaign.json (``info``). A context manager:
    the lock is held inside it."""

    def __init__(self, path: Path, digest: str, info: dict, restart: bool = False):
        self.path, self.digest, self.info, self.restart = Path(path), digest, info, restart
        self._fd = -1

    def __enter__(self) -> "CampaignFolder":
        path = self.path
        if path.exists() and not path.is_dir():
            raise OutputFolderError(path, "is not a folder (a file of that name exists): the "
                                    "campaign needs a folder (--out DIR)",
                                    errno_codes.ENOTDIR)
        with folder_errors(path, "cannot create the campaign folder"):
            path.mkdir(parents=True, exist_ok=True)
        self._lock()
        try:
            with folder_errors(path, "cannot prepare the campaign folder"):
                self._check_spec()
                self._write_info()
        except BaseException:
            self._unlock()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._unlock()

    # --- the lock ------------------------------------------------------------------------
    def _lock(self) -> None:
        import fcntl

        lock = self.path / LOCK_FILE
        with folder_errors(self.path, f"cannot lock the campaign folder ({LOCK_FILE})"):
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = _read_holder(fd)
            os.close(fd)
            if e.errno not in (errno_codes.EWOULDBLOCK, errno_codes.EAGAIN):
                raise OutputFolderError(self.path, f"cannot lock the campaign folder "
                                        f"({LOCK_FILE}): {os_error_text(e)}", e.errno) from None
            raise FolderInUseError(self.path, _in_use(holder), holder) from None
        self._fd = fd
        holder = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
                  "command": shlex.join([Path(sys.argv[0]).name if sys.argv else "python",
                                         *sys.argv[1:]])}
        try:
            with folder_errors(self.path, f"cannot write the lock holder into {LOCK_FILE}"):
                os.ftruncate(fd, 0)
                os.pwrite(fd, (json.dumps(holder) + "\n").encode(), 0)
        except BaseException:
            self._unlock()
            raise

    def _unlock(self) -> None:
        if self._fd < 0:
            return
        fd, self._fd = self._fd, -1
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)  # no holder any more (the next one writes its own)
        os.close(fd)  # releases the lock

    # --- which spec ------------------------------------------------------------------------
    def _check_spec(self) -> None:
        info_path = self.path / INFO_FILE
        old = None
        if info_path.is_file():
            try:
                old = json.loads(info_path.read_text(encoding="utf-8"))
            except (ValueError, UnicodeDecodeError):
                old = {"unreadable": True}
            if not isinstance(old, dict):
                old = {"unreadable": True}
        if self.restart:
            self.clear()
            return
        if old is None or "spec_digest" not in old and not old.get("unreadable"):
            return  # a new folder, or one from before the digest was recorded
        if old.get("spec_digest") != self.digest:
            what = (f"its {INFO_FILE} cannot be read" if old.get("unreadable") else
                    f"it holds the campaign of another spec ({old.get('spec')}, "
                    f"{old.get('cases')} cases, digest {old.get('spec_digest')}; this spec "
                    f"{self.info.get('spec')} has digest {self.digest})")
            raise OutputFolderError(self.path, f"{what}: start over in it with --restart "
                                    "(its cases and progress are removed), or use another "
                                    "--out")

    def clear(self) -> None:
        """Remove the campaign's own files from DIR (not the lock, nothing else)."""
        for name in _FOLDERS:
            sub = self.path / name
            if sub.is_dir():
                for p in sub.iterdir():
                    if p.is_file() and (name == "running" or p.suffix == ".json"):
                        p.unlink()
                with contextlib.suppress(OSError):
                    sub.rmdir()
        for name in (INFO_FILE, PROGRESS_FILE, *TABLE_FILES, *REPORT_FILES):
            with contextlib.suppress(FileNotFoundError):
                (self.path / name).unlink()
        for pattern in REPORT_GLOBS:
            for p in self.path.glob(pattern):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()

    def _write_info(self) -> None:
        """campaign.json, replaced whole (never left half written)."""
        text = json.dumps({**self.info, "spec_digest": self.digest}, indent=2) + "\n"
        tmp = self.path / f".{INFO_FILE}.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.path / INFO_FILE)


def _read_holder(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _in_use(holder: dict) -> str:
    if not holder.get("pid"):
        return (f"is in use by another campaign run (which has not written its name into "
                f"{LOCK_FILE} yet): wait for it to end, or use another --out")
    command = str(holder.get("command", "?"))
    command = command if len(command) <= 1000 else command[:997] + "..."
    return (f"is in use by another campaign run: pid {holder['pid']} on {holder.get('host', '?')}"
            f", started {holder.get('started', '?')} ({command}); wait for it to end (or stop "
            f"it), or use another --out")
