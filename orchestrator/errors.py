"""The orchestrator's exceptions: the project's root (:mod:`..components.errors`), extended.

Each says what, where and what is allowed, in one line; the command line prints it and exits with
code 2 (bad input) unless the command documents another code.
"""
from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Iterator

from ..components.errors import (InputError, LifecycleError, ParameterError, QuadfdiError,
                                 StateError, StepError, one_line)

__all__ = ["QuadfdiError", "ParameterError", "InputError", "StepError", "StateError",
           "LifecycleError", "InputFileError", "SlaveError", "TerminationRequested",
           "NotAvailableError", "OutputFolderError", "FolderInUseError", "folder_errors",
           "os_error_text"]


class InputFileError(QuadfdiError, ValueError):
    """A scenario, sweep spec or system-structure file that cannot be used.

    ``file`` is the path, ``field`` the place inside it (``events[2].variable``), ``value`` what
    was found and ``allowed`` what would have been accepted. The message is one line.
    """

    def __init__(self, file: Any, field: str, value: Any, allowed: str):
        self.file = str(file)
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(one_line(f"{self.file}: {field} = {_short(value)} is not allowed: "
                                  f"{allowed}"))

    def __reduce__(self):  # it crosses process boundaries (campaign workers)
        return type(self), (self.file, self.field, self.value, self.allowed)


def _short(value: Any, limit: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


class SlaveError(QuadfdiError, RuntimeError):
    """A slave (component or FMU) that failed: which one, when (s, or None before the first
    step) and why."""

    def __init__(self, slave: str, time: float | None, message: str):
        self.slave = slave
        self.time = time
        self.message = message
        when = "before the first step" if time is None else f"at t = {time:.6g} s"
        super().__init__(one_line(f"slave {slave!r} failed {when}: {message}"))

    def __reduce__(self):
        return type(self), (self.slave, self.time, self.message)


class TerminationRequested(SlaveError):
    """A slave asked to end the simulation (an FMU's fmi2Discard with fmi2Terminated): not a
    failure. ``time`` (s) is the start of the step it was asked in; ``step_completed`` says
    whether the slave reached that step's end first (its last successful time), in which case
    the master finishes the step and ends the run there, else at ``time``."""

    def __init__(self, slave: str, time: float | None, message: str,
                 step_completed: bool = False):
        self.slave, self.time, self.message = slave, time, message
        self.step_completed = step_completed
        when = "" if time is None else f" in the step from t = {time:.6g} s"
        QuadfdiError.__init__(self, one_line(f"slave {slave!r} requested termination{when}: "
                                             f"{message}"))

    def __reduce__(self):
        return type(self), (self.slave, self.time, self.message, self.step_completed)


class NotAvailableError(QuadfdiError, NotImplementedError):
    """A feature that exists in the interface but is not available here (e.g. an engine, or an
    optional package that is not installed)."""


class OutputFolderError(QuadfdiError, RuntimeError):
    """An output folder that cannot be used: a filesystem error on it (read-only, full, a file
    where a folder should be, no permission), a folder of another campaign, or one held by
    another run (:class:`FolderInUseError`). ``folder`` is the path, ``reason`` why, and
    ``errno`` the OS error number when an OS error was the cause. One line; exit code 2.
    """

    exit_code = 2

    def __init__(self, folder: Any, reason: str, errno: int | None = None):
        self.folder = str(folder)
        self.reason = reason
        self.errno = errno
        super().__init__(one_line(f"{self.folder}: {reason}"))

    def __reduce__(self):
        return type(self), (self.folder, self.reason, self.errno)


class FolderInUseError(OutputFolderError):
    """An output folder locked by another run; ``holder`` is what that run wrote into the lock
    (``pid``, ``host``, ``started``, ``command``; empty when it had not written it yet)."""

    def __init__(self, folder: Any, reason: str, holder: dict):
        self.holder = holder
        super().__init__(folder, reason)

    def __reduce__(self):
        return type(self), (self.folder, self.reason, self.holder)


def os_error_text(e: OSError) -> str:
    """``[Errno 28] No space left on device: 'path'`` (the path when the error names one)."""
    text = f"[Errno {e.errno}] {e.strerror or e}" if e.errno is not None else str(e)
    return text + (f": {str(e.filename)!r}" if e.filename is not None else "")


@contextlib.contextmanager
def folder_errors(folder: Path, doing: str) -> Iterator[None]:
    """An OSError inside becomes an :class:`OutputFolderError`: ``folder: doing: [Errno ...]``."""
    try:
        yield
    except OSError as e:
        raise OutputFolderError(folder, f"{doing}: {os_error_text(e)}", e.errno) from None
