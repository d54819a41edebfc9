"""The FMUs, built once per test session (whichever test module asks first) and unzipped once.

An FMU is unzipped once and every instance loads that copy: extracting again over a loaded
binary would overwrite a mapped shared library.
"""
from __future__ import annotations

from pathlib import Path

from fmpy import extract

from quadfdi.fmus.build import build_fmus

__all__ = ["built_fmus", "unzipped_fmus"]

_CACHE: dict[str, dict[str, Path]] = {}


def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{name: path}`` of the five FMUs, built from the work tree's components/ and fmus/."""
    if "fmus" not in _CACHE:
        paths = build_fmus(tmp_path_factory.mktemp("fmus"))
        _CACHE["fmus"] = {p.stem: p for p in paths}
    return _CACHE["fmus"]


def unzipped_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{name: folder}`` of each FMU extracted once."""
    if "unzipped" not in _CACHE:
        root = tmp_path_factory.mktemp("unzipped")
        _CACHE["unzipped"] = {n: Path(extract(str(p), unzipdir=str(root / n)))
                              for n, p in built_fmus(tmp_path_factory).items()}
    return _CACHE["unzipped"]
