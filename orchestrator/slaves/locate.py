"""Where each SSD component's FMU comes from, and its FMU slaves (nothing is built here).

An SSD component's ``source`` (``resources/plant.fmu``, any relative path inside the system
folder) is looked up next to the SSD first (as in an unpacked ``.ssp``); for a source whose stem
names a registered component it falls back to ``<fmu_dir>/<stem>.fmu``, the project's build
folder (:func:`..fmus.build.default_fmu_dir`) unless another is given. :func:`project_fmus` says
which of those the run needs, so that the caller builds them first (``quadfdi build``, or
:func:`.run.run_scenario`, which does it and says so). A foreign FMU (one the project did not
build, :attr:`.scenario.Scenario.fmus`) is always the file next to the SSD.
"""
from __future__ import annotations

from pathlib import Path

from ...components import component_names
from ..errors import InputFileError

__all__ = ["locate_fmu", "project_fmus", "fmu_slave", "fmu_slaves"]


def _next_to_ssd(system, element) -> Path | None:
    """The file the source names inside the system folder; None for a source that leaves it
    (an absolute path, a scheme, '..')."""
    from ..system.ssd import relative_source

    root = Path(getattr(system, "root", None) or Path(system.file).parent)
    rel = relative_source(element.source)
    return root / rel if rel is not None else None


def default_fmu_dir() -> Path:
    """The folder of the project's FMUs (:func:`..fmus.build.default_fmu_dir`); the FMU build's
    module is imported here, where an FMU is looked for, not by an in-process run (17 ms)."""
    from ...fmus.build import default_fmu_dir as folder

    return folder()


def _is_here(system, element) -> bool:
    here = _next_to_ssd(system, element)
    return here is not None and here.is_file()


def project_fmus(system, fmu_dir: Path | None = None) -> dict[str, Path]:
    """``{component name: FMU path}`` of the project's own FMUs that ``system`` takes from the
    build folder (elements without an FMU next to the SSD whose source stem is registered)."""
    folder = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    out = {}
    for e in system.elements:
        stem = Path(e.source).stem
        if not _is_here(system, e) and stem in component_names():
            out[stem] = folder / f"{stem}.fmu"
    return out


def locate_fmu(system, element, fmu_dir: Path | None = None) -> Path:
    """The FMU file of ``element`` of the SSD ``system``; InputFileError when there is none."""
    if _is_here(system, element):
        return _next_to_ssd(system, element)
    folder = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    candidate = folder / f"{Path(element.source).stem}.fmu"
    if not candidate.is_file():
        raise InputFileError(system.file, f"Component[{element.name}].source", element.source,
                             f"an FMU next to the SSD or in {folder} (quadfdi build)")
    return candidate


def fmu_slave(scenario, element, fmu_dir: Path | None = None):
    """The :class:`.fmu.FmuSlave` of SSD element ``element`` with its parameters: the SSD's
    parameter sets first, the scenario's own parameters over them."""
    from .fmu import FmuSlave

    path = scenario.fmus.get(element.name) if getattr(scenario, "fmus", None) else None
    if path is None:
        path = locate_fmu(scenario.system, element, fmu_dir)
    values = {**scenario.bound.get(element.name, {}),
              **scenario.parameters.get(element.name, {})}
    return FmuSlave(element.name, path, values)


def fmu_slaves(scenario, fmu_dir: Path | None = None) -> list:
    """One :class:`.fmu.FmuSlave` per SSD element, with the scenario's parameters."""
    system = scenario.system
    for e in system.elements:  # every file first: a missing one is a bad input, not a failure
        if e.name not in (getattr(scenario, "fmus", None) or {}):
            locate_fmu(system, e, fmu_dir)
    slaves = []
    try:
        for e in system.elements:
            slaves.append(fmu_slave(scenario, e, fmu_dir))
    except BaseException:
        for s in slaves:
            s.terminate()
        raise
    return slaves
