"""Workarounds for pythonfmu 0.7's native layer, in one place.

pythonfmu 0.7 (the only version these are written for: :data:`SUPPORTED`, checked by
:func:`check_version` at build time and when an FMU loads) has three habits an FMU must live with:

* each ``fmi2Instantiate`` runs its ``findClass``, which executes the wrapper module again in its
  namespace and then releases that dict, a borrowed reference: after a few instances the module
  is freed (``NameError``, then a crash). :func:`hold_namespace` balances it;
* after a Python exception its ``handle_py_exception`` releases the instance, its class and its
  log queue, and its destructor (``fmi2FreeInstance``) releases them again: freeing an instance
  that failed touches freed memory. :func:`guarded` balances it for every callback;
* it turns any Python exception into fmi2Fatal and a ``False`` from ``do_step`` into fmi2Discard:
  it cannot return fmi2Error. :func:`guarded` logs the message first, with fmi2Error status for
  the project's own errors and fmi2Fatal for anything else; the FMUs' native layer
  (``fmus/native/quadfdi_fmi2.c``) returns fmi2Error for a call whose first such message has
  fmi2Error status.

With a native layer that does not release twice, the cost is one leaked instance per failure and
a namespace that lives until the process ends, as it would anyway.
"""
from __future__ import annotations

import ctypes
import functools
from typing import Any

__all__ = ["SUPPORTED", "check_version", "hold_namespace", "guarded"]

#: the pythonfmu release whose native layer these workarounds are written for
SUPPORTED = "0.7"


def check_version(version: str) -> None:
    """Raise RuntimeError unless ``version`` is a pythonfmu 0.7.x release."""
    parts = str(version).split(".")
    if ".".join(parts[:2]) != SUPPORTED:
        raise RuntimeError(f"pythonfmu {version} is not supported: these FMUs work around the "
                           f"native layer of pythonfmu {SUPPORTED}.x (see fmus/pythonfmu07.py)")


def _incref(obj: Any) -> None:
    """Give ``obj`` one reference that nobody owns (see the two callers for why)."""
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    incref(obj)


def hold_namespace(namespace: dict) -> None:
    """Balance the reference pythonfmu 0.7 drops from the wrapper module's namespace; the
    wrapper calls this from its module code, so each execution adds the reference its release
    takes."""
    _incref(namespace)


def _survive_native_cleanup(slave) -> None:
    for obj in (slave, type(slave), slave.log_queue):
        _incref(obj)


def guarded(method):
    """Log a callback's exception on the FMU logger before it reaches pythonfmu (fmi2Fatal), and
    balance the references pythonfmu then releases twice. ``self._errors`` are the exception
    types logged with fmi2Error status (the message alone); others are logged as fmi2Fatal."""
    from pythonfmu.enums import Fmi2Status

    @functools.wraps(method)
    def call(self, *args):
        try:
            return method(self, *args)
        except Exception as exc:
            if isinstance(exc, getattr(self, "_errors", ())):
                self.log(f"{method.__name__}: {exc}", Fmi2Status.error)
            else:
                self.log(f"{method.__name__}: {type(exc).__name__}: {exc}", Fmi2Status.fatal)
            _survive_native_cleanup(self)
            raise

    return call
