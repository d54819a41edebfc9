"""The project's exceptions: one root, each saying what, where and what is allowed.

:class:`QuadfdiError` is the root of every error the project raises on purpose; the models raise
the three below, the orchestrator and the FMU build extend the root (``orchestrator.errors``,
``fmus.build.BuildError``). Each subclasses the built-in that fits (``ValueError`` for a bad
value), so a caller may catch either.
"""
from __future__ import annotations

from typing import Any

__all__ = ["QuadfdiError", "ParameterError", "InputError", "StepError", "StateError",
           "LifecycleError", "one_line"]


class QuadfdiError(Exception):
    """Root of every error the project raises on purpose."""


def one_line(text: str) -> str:
    """``text`` with every run of white space folded into one space."""
    return " ".join(str(text).split())


class _ValueNotAllowed(QuadfdiError, ValueError):
    """``<kind> <component>.<name> = <value> is not allowed: <allowed>``."""

    kind = ""

    def __init__(self, name: str, value: Any, allowed: str, component: str = ""):
        where = f"{component}.{name}" if component else name
        what = f"{self.kind} {where}" if self.kind else where
        super().__init__(one_line(f"{what} = {value!r} is not allowed: {allowed}"))
        self.name = name
        self.value = value
        self.allowed = allowed
        self.component = component

    def __reduce__(self):  # it crosses process boundaries (campaign workers)
        return type(self), (self.name, self.value, self.allowed, self.component)


class ParameterError(_ValueNotAllowed):
    """A parameter value outside what is allowed; the message names it, the value and the range."""

    kind = "parameter"


class InputError(_ValueNotAllowed):
    """A non-finite or out-of-range input value, or a step that cannot be taken."""

    kind = "input"


class StepError(_ValueNotAllowed):
    """A communication step that cannot be taken (its size, or the life-cycle phase)."""


class StateError(QuadfdiError, ValueError):
    """A saved state that cannot be restored here; the message says why."""


class LifecycleError(QuadfdiError, RuntimeError):
    """A call out of the life-cycle order (e.g. a step before initialization)."""
