"""The components as FMI 2.0 co-simulation FMUs (pythonfmu): build and validation API.

``build_fmus(out_dir="build/fmus", names=None) -> list[Path]`` and
``validate_fmus(paths) -> dict[Path, list[str]]`` (see :mod:`.build`). The ``quadfdi_*.py``
modules here are the FMU wrappers; they run only inside an FMU.
"""
from __future__ import annotations

__all__ = ["FMU_NAMES", "BuildError", "build_fmus", "validate_fmus"]


def __getattr__(name: str):
    # lazy, so that ``python -m quadfdi.fmus.build`` does not find .build imported already
    if name in __all__:
        from . import build
        return getattr(build, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
