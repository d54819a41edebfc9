"""Shared fixtures: the FMUs built once per session from the work tree (the mock factory is
``mocks.make_component``).

``QUADFDI_FMU_DIR`` points at the session's FMU folder for the whole run (spawned workers
inherit it), so anything that runs the cosim engine without naming a folder uses FMUs built from
this work tree, never a stale ``build/fmus``; ``QUADFDI_FMU_CACHE`` at a folder of the session
for the FMUs our master unpacks (:mod:`quadfdi.orchestrator.slaves.unpacked`), not the user's.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest
from fmpy import extract

from quadfdi.fmus.build import FMU_NAMES, ensure_fmus

_SESSION_FMUS: Path | None = None


@pytest.fixture(scope="session", autouse=True)
def _session_fmu_folder(tmp_path_factory):
    global _SESSION_FMUS
    _SESSION_FMUS = tmp_path_factory.mktemp("fmus")
    values = {"QUADFDI_FMU_DIR": str(_SESSION_FMUS),
              "QUADFDI_FMU_CACHE": str(tmp_path_factory.mktemp("unpacked"))}
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def fmu_dir(_session_fmu_folder) -> Path:
    """The folder of the project's FMUs, built once from the work tree."""
    ensure_fmus(_SESSION_FMUS)
    return _SESSION_FMUS


@pytest.fixture(scope="session")
def fmus(fmu_dir) -> dict[str, Path]:
    """``{name: path}`` of every FMU."""
    return {n: fmu_dir / f"{n}.fmu" for n in FMU_NAMES}


@pytest.fixture(scope="session")
def unzipped(fmus, tmp_path_factory) -> dict[str, Path]:
    """``{name: folder}`` of each FMU extracted once: every instance loads that copy
    (extracting again over a loaded binary would overwrite a mapped shared library)."""
    root = tmp_path_factory.mktemp("unzipped")
    return {n: Path(extract(str(p), unzipdir=str(root / n))) for n, p in fmus.items()}
