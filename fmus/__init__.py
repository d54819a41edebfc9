"""The components as FMI 2.0 co-simulation FMUs (pythonfmu): build and validation.

:func:`build_fmus`, :func:`ensure_fmus` (see :mod:`.build`) and :func:`validate_fmus` (see
:mod:`.validate`);
:mod:`.adapter` is the FMI adapter each FMU ships (with :mod:`.pythonfmu07`, the workarounds for
pythonfmu's native layer), :mod:`.wrapper` the one template of the module pythonfmu loads, and
:mod:`.native` builds the FMUs' own Linux binary (``native/quadfdi_fmi2.c``: loads a Python
for hosts that have none, forwards to pythonfmu's binary).
"""
from __future__ import annotations

__all__ = ["FMU_NAMES", "BuildError", "build_fmus", "ensure_fmus", "validate_fmus",
           "default_fmu_dir"]


def __getattr__(name: str):
    # lazy, so that ``python -m quadfdi.fmus.build`` does not find .build imported already
    if name == "validate_fmus":
        from . import validate
        return validate.validate_fmus
    if name in __all__:
        from . import build
        return getattr(build, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
