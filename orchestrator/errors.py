"""The orchestrator's exceptions: one root, each saying what, where and what is allowed."""
from __future__ import annotations

from typing import Any

__all__ = ["QuadfdiError", "InputFileError", "SlaveError", "NotAvailableError"]


class QuadfdiError(Exception):
    """Root of every error the orchestrator raises on purpose."""


class InputFileError(QuadfdiError, ValueError):
    """A scenario or system-structure file that cannot be used.

    ``file`` is the path, ``field`` the place inside it (``events[2].variable``), ``value`` what
    was found and ``allowed`` what would have been accepted. The message is one line.
    """

    def __init__(self, file: Any, field: str, value: Any, allowed: str):
        self.file = str(file)
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(_one_line(f"{self.file}: {field} = {value!r} is not allowed: {allowed}"))


class SlaveError(QuadfdiError, RuntimeError):
    """A slave (component) that failed at run time: which one, when (s) and why."""

    def __init__(self, slave: str, time: float, message: str):
        self.slave = slave
        self.time = time
        self.message = message
        super().__init__(_one_line(f"slave {slave!r} failed at t = {time:.6g} s: {message}"))


class NotAvailableError(QuadfdiError, NotImplementedError):
    """A feature that exists in the interface but not yet in this version (e.g. an engine)."""


def _one_line(text: str) -> str:
    return " ".join(text.split())
