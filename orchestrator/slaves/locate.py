"""Where each SSD component's FMU comes from, and its FMU slaves (nothing is built here).

An SSD component's ``source`` (``resources/plant.fmu``) is looked up next to the SSD first (as in
an unpacked ``.ssp``); for a source whose stem names a registered component it falls back to
``<fmu_dir>/<stem>.fmu``, the project's build folder (:func:`..fmus.build.default_fmu_dir`)
unless another is given. :func:`project_fmus` says which of those the run needs, so that the
caller builds them first (``quadfdi build``, or :func:`.run.run_scenario`, which does it and says
so).
"""
from __future__ import annotations

from pathlib import Path

from ...components import component_names
from ...fmus.build import default_fmu_dir
from ..errors import InputFileError

__all__ = ["locate_fmu", "project_fmus", "fmu_slaves"]


def _next_to_ssd(system, element) -> Path:
    root = Path(getattr(system, "root", None) or Path(system.file).parent)
    return root / element.source


def project_fmus(system, fmu_dir: Path | None = None) -> dict[str, Path]:
    """``{component name: FMU path}`` of the project's own FMUs that ``system`` takes from the
    build folder (elements without an FMU next to the SSD whose source stem is registered)."""
    folder = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    out = {}
    for e in system.elements:
        stem = Path(e.source).stem
        if not _next_to_ssd(system, e).is_file() and stem in component_names():
            out[stem] = folder / f"{stem}.fmu"
    return out


def locate_fmu(system, element, fmu_dir: Path | None = None) -> Path:
    """The FMU file of ``element`` of the SSD ``system``; InputFileError when there is none."""
    here = _next_to_ssd(system, element)
    if here.is_file():
        return here
    folder = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    candidate = folder / f"{Path(element.source).stem}.fmu"
    if not candidate.is_file():
        raise InputFileError(system.file, f"Component[{element.name}].source", element.source,
                             f"an FMU next to the SSD or in {folder} (quadfdi build)")
    return candidate


def fmu_slaves(scenario, fmu_dir: Path | None = None) -> list:
    """One :class:`.fmu.FmuSlave` per SSD element, with the scenario's parameters."""
    from .fmu import FmuSlave

    system = scenario.system
    paths = [locate_fmu(system, e, fmu_dir) for e in system.elements]
    slaves = []
    try:
        for e, path in zip(system.elements, paths):
            # the SSD's parameter sets first, the scenario's own parameters over them
            values = {**scenario.bound.get(e.name, {}), **scenario.parameters.get(e.name, {})}
            slaves.append(FmuSlave(e.name, path, values))
    except BaseException:
        for s in slaves:
            s.terminate()
        raise
    return slaves
